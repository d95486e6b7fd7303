"""The time step of a coupled run: its stability limits, the chosen dt, the DEM sub-steps.

Limits [s] (`limits`, by name; `rockfall check` prints them and scripts parse them):
- "structure:<component>": each structural component's stable explicit step, "structure" the
  smallest of them (of the components not sub-stepped, when some are);
- "sub-steps:<component>": a sub-stepped truss's bound on the structure step (its
  `substep_max_ratio` x its own step: beyond it the split resonates, sub_stepping);
- "contact-net node": a rock on the lightest free net node (contact spring + dashpot), with
  "structure+contact" the node carrying the membrane's stiffness as well. With the explicit
  net dashpot (coupling.net_dashpot = "explicit") the notes' damped bound and the two
  frequencies added in quadrature; with the implicit one (the default of the weak scheme,
  coupling.net_dashpot module) the bound dt^2 (k + K) <= 4 m + c dt / 2, which does not shrink
  with the node mass;
- "contact-net resolution" (implicit net dashpot only): the shortest rock-net contact / 50:
  the structure step resolves each contact as the DEM's recommended step does (the dashpot
  force is held over a structure step, the net sees the rock's elastic force a step late).
The stable step is the smallest binding limit (the strong scheme treats the contact on the
net implicitly: its two contact limits do not bind); dt = "auto" is time.safety x it, or the
DEM's recommended step when nothing else binds. A given dt above it is refused unless
time.force_dt. The DEM sub-steps per structure step: enough for its recommended step and at
least the sliding cables' sub-steps (structure.sub_steps), or coupling.subcycles.
"""
import math

import numpy as np

from .scene import SceneError, check_run_size


class TimeStepPolicy:
    """Computed once from the scene and the built Model (raises SceneError for a dt, a
    subcycles value or a run size the scene may not have). Attributes: limits, stable_dt,
    dt, subcycles, n_steps, dem_dt_recommended (None without rocks), dem_reasons,
    binding_limit, dt_net, dt_over_net, strong (the scheme is "strong")."""

    def __init__(self, scene, model):
        self.scene = scene
        self.model = model
        self._choose()

    def _choose(self):
        sc, m = self.scene, self.model
        t = sc["time"]
        limits = {}
        strong = self.strong = sc["coupling"]["scheme"] == "strong"
        self.sub_stepped, self.sub_steps, per = [], 1, {}
        if m.structure is not None:
            dt_s, per = m.structure.stable_dt()
            limits.update({f"structure:{k}": v for k, v in per.items()})
            limits["structure"] = dt_s
            self.sub_stepped = self._sub_step_candidates(per, strong)
            if self.sub_stepped:
                # the rest of the structure's step; the sub-stepped ones bound the sub-step
                limits["structure"] = m.structure.damped_step(
                    min([v for k, v in per.items() if k not in self.sub_stepped], default=math.inf))
                limits.update(self._sub_step_caps(per))
        if strong and m.interface is None:
            raise SceneError(f"{sc['_file']}: coupling.scheme: \"strong\" needs rocks and a membrane (a DEM-FEM interface)")
        self.implicit_net_dashpot = self._net_dashpot(strong)
        if m.interface is not None:
            limits["contact-net node"] = self.contact_node_dt()
            limits["structure+contact"] = self.contact_node_dt(limits["structure"])
            if self.implicit_net_dashpot:
                limits["contact-net resolution"] = self.net_contact_resolution_dt()
        binding = self._binding(limits)
        stable = min(binding.values()) if binding else math.inf
        self.dem_dt_recommended = None
        if m.dem is not None:
            self.dem_dt_recommended, self.dem_reasons = m.dem.recommended_time_step(self.impact_speed())
        if t["dt"] == "auto":
            dt = t["safety"] * stable if math.isfinite(stable) else self.dem_dt_recommended
        else:
            dt = t["dt"]
            if dt > stable and not t["force_dt"]:
                worst = min(binding, key=binding.get)
                raise SceneError(f"{sc['_file']}: time.dt: {dt:.4g} s is above the stable step {stable:.4g} s "
                                 f"(set by {worst}); lower it, use \"auto\", or set time.force_dt = true")
        if dt > t["end"]:
            dt = t["end"]
        self.sub_steps = self._sub_step_count(dt, per)
        if self.sub_stepped and self.sub_steps == 1:
            # dt needs no sub-steps: plain steps, the limits as without candidates
            self.sub_stepped = []
            limits = {k: v for k, v in limits.items() if not k.startswith("sub-steps:")}
            limits["structure"] = dt_s
            binding = self._binding(limits)
            stable = min(binding.values())
        self.dt = dt
        self.stable_dt = stable
        self.limits = limits
        self._name_binding_limit(binding)
        self.subcycles = self._subcycles(dt)
        self.n_steps = int(math.ceil(t["end"] / dt - 1e-9))
        check_run_size(sc, dt, self.n_steps, self.subcycles, stable,
                       min(binding, key=binding.get) if binding else "the DEM contact step",
                       m.structure is not None)

    def _sub_step_candidates(self, per, strong):
        """Names of the components structure.sub_steps may sub-step: the sub-steppable ones
        (sliding cables, trusses) whose stable step is below the rest's; with a given count
        all of them if none is; SceneError for a value that does not apply."""
        sc = self.scene
        mode = sc["structure"]["sub_steps"]
        if mode == "off":
            return []
        if mode != "auto" and (isinstance(mode, str) or mode != int(mode) or mode < 2):
            raise SceneError(f"{sc['_file']}: structure.sub_steps: must be \"auto\", \"off\" or an integer >= 2 "
                             f"(got {mode!r})")
        able = [c.name for c in self.model.structure.components if c.sub_steps]
        if mode != "auto" and (strong or not able):
            why = "the strong scheme needs the structure's step affine in the interface force" if strong else \
                "the scene has no component that can be sub-stepped (a sliding cable or a truss)"
            raise SceneError(f"{sc['_file']}: structure.sub_steps: {mode:g} does not apply: {why}; leave it \"auto\"")
        if strong:
            return []
        rest = min([v for k, v in per.items() if k not in able], default=math.inf)
        fast = [k for k in able if per[k] < rest]
        if mode != "auto" and not fast:
            return able
        return fast

    def _sub_step_count(self, dt, per):
        """The sub-steps per step of the candidates (1: none needed, or no candidates);
        SceneError for a given count whose sub-step is above their stable step."""
        if not self.sub_stepped:
            return 1
        sc, s = self.scene, self.model.structure
        fast = s.damped_step(min(per[k] for k in self.sub_stepped))
        mode = sc["structure"]["sub_steps"]
        if mode == "auto":
            n = max(1, int(math.ceil(dt / (sc["time"]["safety"] * fast) * (1 - 1e-12))))
        else:
            n = int(mode)
            if dt / n > fast and not sc["time"]["force_dt"]:
                raise SceneError(f"{sc['_file']}: structure.sub_steps: {n} sub-steps of dt = {dt:.4g} s are "
                                 f"{dt / n:.4g} s, above the stable step {fast:.4g} s of "
                                 f"{', '.join(self.sub_stepped)}; raise it or use \"auto\"")
        return n

    def _binding(self, limits):
        """The limits that bound dt: strong coupling treats the contact on the net implicitly
        (its node limits do not bind); a sub-stepped component bounds its sub-step, not dt."""
        strong = self.strong
        return {k: v for k, v in limits.items() if not (strong and k in ("contact-net node", "structure+contact"))
                and not (k.startswith("structure:") and k[len("structure:"):] in self.sub_stepped)}

    def _sub_step_caps(self, per):
        """"sub-steps:<name>": the structure step up to which a sub-stepped component's
        sub-steps are stable, `substep_max_ratio` x its own step (None: no bound) [s]."""
        comps = {c.name: c for c in self.model.structure.components}
        return {f"sub-steps:{k}": comps[k].substep_max_ratio * per[k] for k in self.sub_stepped
                if comps[k].substep_max_ratio is not None}

    def _subcycles(self, dt):
        sc = self.scene
        sub = sc["coupling"]["subcycles"]
        if self.model.dem is None:
            return 0
        if sub == "auto":
            # with sub-stepped cables the DEM steps as they do: the DEM books its dashpot and
            # friction work with the half-step velocity it evaluates them at, an error first
            # order in its step; at one DEM step per structure step of 0.8 x the net's a
            # cluster's landing costs ~1 % of balance (T089 1.09 %, T092 0.34 %; with 4 DEM
            # sub-steps 0.11 % and 0.15 %), for the same cost (T092 impact 6.7-7.6 s, 6.9-7.5 s)
            return max(1, int(math.ceil(dt / self.dem_dt_recommended * (1 - 1e-12))), self.sub_steps)
        if sub != int(sub) or sub < 1:
            raise SceneError(f"{sc['_file']}: coupling.subcycles: must be \"auto\" or an integer >= 1 (got {sub})")
        return int(sub)

    def _net_dashpot(self, strong):
        """True if the weak scheme takes the net's contact dashpots implicitly
        (coupling.net_dashpot, coupling.net_dashpot module); SceneError where the key does not
        apply."""
        sc = self.scene
        mode = sc["coupling"]["net_dashpot"]
        if mode != "auto" and (strong or self.model.interface is None):
            why = "the strong scheme treats the contact implicitly" if strong else \
                "the scene has no rocks on a net (no DEM-FEM interface)"
            raise SceneError(f"{sc['_file']}: coupling.net_dashpot: \"{mode}\" does not apply: {why}; "
                             f"leave it \"auto\"")
        return not strong and self.model.interface is not None and mode != "explicit"

    def net_contact_resolution_dt(self, steps_per_contact=50):
        """The structure step that resolves the shortest rock-net contact (the law's contact
        duration on the net's material at the current approach speed) by steps_per_contact
        steps [s], as the DEM's recommended step does for its own contacts: with the implicit
        net dashpot the dashpot force is held over a structure step and the net takes the
        rock's elastic force a step late, so this, not stability, bounds a stiff contact
        (E_DE = 3e10 on an 8 x 8 net: 3 % energy error at 1/16 of the contact, 0.3 % at 1/25)."""
        dem = self.model.dem
        net_mat = dem.triangle_sets[self.model.net_set].material
        speed = self.impact_speed()
        return min((dem.law.contact_duration(mat, net_mat, float(cl.radii.min()), cl.mass, speed)
                    for cl, mat, _ in dem.rocks), default=math.inf) / steps_per_contact

    def contact_node_dt(self, dt_structure=None):
        """The contact step of the lightest free net node [s], for every rock against the
        net's material at the current approach speed and at least its initial overlap.
        Explicit dashpot: the law's two-body estimate (ContactLaw.node_contact_dt); with
        dt_structure [s] (the "structure+contact" limit) a net node in contact carries the
        membrane's and the contact's stiffness: their frequencies add in quadrature
        (omega^2 <= omega_s^2 + omega_c^2, Weyl). Implicit dashpot: the largest dt with
        dt^2 (k + K) <= 4 m + c dt / 2 (coupling.net_dashpot; K = 4 m / dt_structure^2 the
        node's share of the structure's stiffness, m the two-body mass) with c dt / 2 in
        place of 2 c dt (coupling.net_dashpot: the staggered elastic force)."""
        dem, itf = self.model.dem, self.model.interface
        m_node = itf.min_free_node_mass()
        if not math.isfinite(m_node):
            return math.inf if dt_structure is None else dt_structure
        net_mat = dem.triangle_sets[self.model.net_set].material
        speed = self.impact_speed()
        overlap = self.initial_net_overlap()
        out = math.inf
        for i, (cl, mat, _) in enumerate(dem.rocks):
            args = (mat, net_mat, float(cl.radii.max()), cl.mass)
            spring = dem.law.node_contact_spring(*args, speed, float(overlap[i])) \
                if self.implicit_net_dashpot else None
            if spring is None:
                dt = dem.law.node_contact_dt(*args, m_node, speed, float(overlap[i]))
                if dt_structure is not None:
                    dt = 1.0 / math.sqrt(1.0 / dt_structure ** 2 + 1.0 / dt ** 2)
            else:
                k, c = spring
                dt = implicit_dashpot_dt(k, c, 1.0 / (1.0 / cl.mass + 1.0 / m_node), dt_structure)
            out = min(out, dt)
        return out

    def initial_net_overlap(self):
        """Largest initial overlap [m] of each rock's spheres with the net's triangles (0 if
        none): sphere radius minus the distance of its centre to the nearest triangle."""
        from dem.triangle_geometry import point_triangle_distance2
        dem, itf = self.model.dem, self.model.interface
        x, _ = itf.pull()
        x = np.ascontiguousarray(x)
        tri = itf.triangles
        sx, sr = dem.sphere_positions()
        rock_of = dem.sph_rock
        out = np.zeros(len(dem.rocks))
        lo = x[tri].min(axis=1)
        hi = x[tri].max(axis=1)
        for k in range(len(sr)):
            p, r = sx[k], float(sr[k])
            near = np.nonzero(((lo - r <= p) & (p <= hi + r)).all(axis=1))[0]
            if not len(near):
                continue
            d2 = min(point_triangle_distance2(p[0], p[1], p[2], x, *(int(n) for n in tri[j])) for j in near)
            out[rock_of[k]] = max(out[rock_of[k]], r - math.sqrt(d2))
        return out

    def impact_speed(self):
        """The fastest rock surface point [m/s] (centre speed + spin x bounding radius), at
        least 1 m/s."""
        dem = self.model.dem
        w = dem.angular_velocities
        return max([1.0] + [float(np.linalg.norm(dem.vel[i]) + np.linalg.norm(w[i]) * cl.bounding_radius)
                            for i, (cl, _, _) in enumerate(dem.rocks)])

    def _name_binding_limit(self, binding):
        """binding_limit: the named limit that sets the stable step (the aggregate "structure"
        is reported by its component); dt_net: the net's own stable step (the smallest
        membrane component's) [s]; dt_over_net: dt / dt_net (None without a membrane)."""
        named = {k: v for k, v in binding.items() if k != "structure"}
        self.binding_limit = min(named, key=named.get) if named else "DEM contact step"
        s = self.model.structure
        mem = [self.limits[f"structure:{c.name}"] for c in (s.components if s else [])
               if c.cell_name == "triangle" and f"structure:{c.name}" in self.limits]
        self.dt_net = min(mem) if mem else None
        self.dt_over_net = self.dt / self.dt_net if self.dt_net else None

    def report(self):
        """{binding_limit, dt_net, dt_over_net, sub_steps} for describe() and summary.json;
        sub_steps: {components, n, dt} (the sub-stepped components, their sub-steps per step
        and the sub-step [s]) or None."""
        sub = {"components": list(self.sub_stepped), "n": self.sub_steps, "dt": self.dt / self.sub_steps} \
            if self.sub_stepped else None
        return {"binding_limit": self.binding_limit, "dt_net": self.dt_net, "dt_over_net": self.dt_over_net,
                "sub_steps": sub}


def implicit_dashpot_dt(k, c, m, dt_structure=None):
    """Largest dt [s] with dt^2 (k + K) <= 4 m + c dt / 2 for a mass m [kg] on a spring k
    [N/m] (plus K = 4 m / dt_structure^2) with a dashpot c [N s/m] taken at the end velocity
    (coupling.net_dashpot); (c / 2 + sqrt(c^2 / 4 + 16 k m)) / (2 k) without the structure,
    c / (2 k) for a massless node."""
    a = k / m + (4.0 / dt_structure ** 2 if dt_structure is not None else 0.0)
    if not a > 0:
        return math.inf
    b = 0.5 * c / m
    return (b + math.sqrt(b * b + 16.0 * a)) / (2.0 * a)
