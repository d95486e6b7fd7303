"""PNG plots of a run, made from its CSV files (so they can be redone from any output folder).

trajectory.png  side view (z horizontal, y vertical, the paper's Fig. 12) of each rock's path
                and the free-fall parabola from the same initial state down to y_ground
velocity.png    v_z and v_y over time (Fig. 15)
angular_velocity.png  the angular velocity components and magnitude (Fig. 14)
rope_forces.png largest axial force per rope/post/cable component
energy.png      energy terms and the balance error
energy_budget.png  where the energy went, stacked: kinetic, strain by component, dissipation
                by mechanism, against the energy supplied (energy_budget)
reactions.png   support group and anchor reactions, raw and filtered (plot_reactions)
Each PNG is written atomically (coupling.atomic_files).
"""
import os

import numpy as np

from .atomic_files import atomic_write
from .outputs import ENERGY_COLUMNS, read_csv


def _save(fig, out, name):
    """The figure as out/name, written atomically (temp file + rename)."""
    with atomic_write(os.path.join(out, name), "wb") as f:
        fig.savefig(f, format="png", dpi=110)


def free_fall(p0, v0, g, t):
    """Positions (len(t), 3) of a point mass from p0 with v0 under constant g."""
    t = np.asarray(t)[:, None]
    return np.asarray(p0)[None, :] + np.asarray(v0)[None, :] * t + 0.5 * np.asarray(g)[None, :] * t ** 2


def make_plots(out, gravity=(0.0, -9.81, 0.0), ground_y=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    made = []
    rp = os.path.join(out, "rocks.csv")
    if os.path.exists(rp):
        rocks = read_csv(rp)
        names = sorted(set(rocks["rock"])) if rocks["t"] else []
        if names:
            cols = {k: np.array(v) if k != "rock" else np.array(v, dtype=object) for k, v in rocks.items()}
            fig, ax = plt.subplots(figsize=(6, 6))
            for n in names:
                m = cols["rock"] == n
                ax.plot(cols["z"][m], cols["y"][m], label=f"{n}")
                p0 = [cols[c][m][0] for c in ("x", "y", "z")]
                v0 = [cols[c][m][0] for c in ("vx", "vy", "vz")]
                t = np.linspace(0, max(cols["t"][m][-1] - cols["t"][m][0], 1e-9) * 1.5, 200)
                ff = free_fall(p0, v0, gravity, t)
                stop = ground_y if ground_y is not None else cols["y"][m].min()
                keep = ff[:, 1] >= stop
                ax.plot(ff[keep, 2], ff[keep, 1], "--", label=f"{n} free fall")
            ax.set_xlabel("z [m]"); ax.set_ylabel("y [m]"); ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True); ax.legend(); ax.set_title("rock path, side view")
            _save(fig, out, "trajectory.png"); plt.close(fig); made.append("trajectory.png")
            fig, ax = plt.subplots(figsize=(7, 4))
            for n in names:
                m = cols["rock"] == n
                ax.plot(cols["t"][m], cols["vz"][m], label=f"{n} v_z")
                ax.plot(cols["t"][m], cols["vy"][m], label=f"{n} v_y")
            ax.set_xlabel("t [s]"); ax.set_ylabel("velocity [m/s]"); ax.grid(True); ax.legend()
            _save(fig, out, "velocity.png"); plt.close(fig); made.append("velocity.png")
            fig, ax = plt.subplots(figsize=(7, 4))
            for n in names:
                m = cols["rock"] == n
                for c in ("wx", "wy", "wz"):
                    ax.plot(cols["t"][m], cols[c][m], label=f"{n} {c}")
            ax.set_xlabel("t [s]"); ax.set_ylabel("angular velocity [rad/s]"); ax.grid(True); ax.legend()
            _save(fig, out, "angular_velocity.png"); plt.close(fig)
            made.append("angular_velocity.png")
    fp = os.path.join(out, "forces.csv")
    if os.path.exists(fp):
        f = read_csv(fp)
        if f["t"] and len(f) > 1:
            fig, ax = plt.subplots(figsize=(7, 4))
            for k, v in f.items():
                if k != "t":
                    ax.plot(f["t"], np.array(v) / 1e3, label=k)
            ax.set_xlabel("t [s]"); ax.set_ylabel("axial force [kN]"); ax.grid(True); ax.legend()
            _save(fig, out, "rope_forces.png"); plt.close(fig); made.append("rope_forces.png")
    ep = os.path.join(out, "energy.csv")
    if os.path.exists(ep):
        e = read_csv(ep)
        if e["t"]:
            fig, ax = plt.subplots(figsize=(7, 4))
            for k, v in e.items():
                if k in ENERGY_COLUMNS[1:]:
                    ax.plot(e["t"], v, label=k)
            ax.set_xlabel("t [s]"); ax.set_ylabel("energy [J]"); ax.grid(True); ax.legend(fontsize=7)
            _save(fig, out, "energy.png"); plt.close(fig); made.append("energy.png")
    made += energy_budget(out)
    made += plot_reactions(out)
    return made


def budget_series(energy):
    """The stacked energy budget from energy.csv columns ({name: list}): (t, [(label, values)])
    of the non-negative parts where the energy went (kinetic, strain by component, dissipation
    by mechanism), and the supplied energy (work of loads + potential energy released) as a
    reference line."""
    t = np.asarray(energy["t"], dtype=float)
    parts = [("kinetic rocks", energy["kinetic_rocks"]), ("kinetic structure", energy["kinetic_structure"])]
    split = [k for k in energy if ":" in k or k.startswith(("strain_", "dissipated_"))]
    if not split:         # an older run: the totals only
        split = ["strain", "dissipated"]
    parts += [(k, energy[k]) for k in split]
    parts = [(k, np.asarray(v, dtype=float)) for k, v in parts]
    g = np.asarray(energy["gravity_potential"], dtype=float)
    supplied = np.asarray(energy["external_work"], dtype=float) - (g - g[0])
    return t, parts, supplied


def energy_budget(out):
    """energy_budget.png: the energy budget of a run stacked over time (`budget_series`).
    Returns the list of files written ([] without energy.csv or rows)."""
    ep = os.path.join(out, "energy.csv")
    if not os.path.exists(ep):
        return []
    e = read_csv(ep)
    if not e["t"]:
        return []
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t, parts, supplied = budget_series(e)
    e0 = sum(v[0] for _, v in parts)
    parts = [(k, v) for k, v in parts if np.nanmax(np.abs(v), initial=0.0) > 0]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if parts:
        ax.stackplot(t, *[np.nan_to_num(v) for _, v in parts], labels=[k for k, _ in parts])
    ax.plot(t, supplied + e0, "k--", lw=1.2, label="initial energy + supplied")
    ax.set_xlabel("t [s]"); ax.set_ylabel("energy [J]"); ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("energy budget")
    fig.tight_layout()
    _save(fig, out, "energy_budget.png"); plt.close(fig)
    return ["energy_budget.png"]


def plot_reactions(out):
    """reactions.png: the resultant reaction force [kN] over time; top: each support group,
    raw (thin) and CFC-filtered (thick) if reactions_filtered.csv exists; bottom (if the file
    has per-anchor columns): each anchor / post foot, filtered if available.
    Returns the list of files made."""
    rp = os.path.join(out, "reactions.csv")
    if not os.path.exists(rp):
        return []
    r = read_csv(rp)
    if not r["t"]:
        return []
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fp = os.path.join(out, "reactions_filtered.csv")
    rf = read_csv(fp) if os.path.exists(fp) else None

    def resultant(table, g):
        return np.linalg.norm(np.array([table[g + ".F" + a] for a in "xyz"]), axis=0) / 1e3

    names = [c[:-3] for c in list(r)[1::3]]
    groups = [g for g in names if "." not in g]
    nodes = [g for g in names if "." in g]
    fig, axes = plt.subplots(2 if nodes else 1, 1, figsize=(8, 7 if nodes else 4), squeeze=False, sharex=True)
    ax = axes[0, 0]
    for g in groups:
        line, = ax.plot(r["t"], resultant(r, g), lw=0.5 if rf else 1.4, alpha=0.5 if rf else 1.0,
                        label=g + (" (raw)" if rf else ""))
        if rf is not None:
            ax.plot(rf["t"], resultant(rf, g), color=line.get_color(), lw=1.6, label=g + " (filtered)")
    ax.set_ylabel("group reaction [kN]"); ax.grid(True); ax.legend(fontsize=7)
    if nodes:
        ax = axes[1, 0]
        src = rf if rf is not None else r
        for g in nodes:
            ax.plot(src["t"], resultant(src, g), lw=1.0, label=g)
        ax.set_ylabel("anchor reaction [kN]" + (" (filtered)" if rf is not None else ""))
        ax.grid(True); ax.legend(fontsize=6, ncol=4)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    _save(fig, out, "reactions.png"); plt.close(fig)
    return ["reactions.png"]
