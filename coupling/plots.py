"""PNG plots of a run, made from its CSV files (so they can be redone from any output folder).

trajectory.png  side view (z horizontal, y vertical, the paper's Fig. 12) of each rock's path
                and the free-fall parabola from the same initial state down to y_ground
velocity.png    v_z and v_y over time (Fig. 15)
angular_velocity.png  the angular velocity components and magnitude (Fig. 14)
rope_forces.png largest axial force per rope/post/cable component
energy.png      energy terms and the balance error
energy_budget.png  where the energy went, stacked: kinetic, strain by component, dissipation
                by mechanism, against the energy supplied (energy_budget)
"""
import os

import numpy as np

from .outputs import ENERGY_COLUMNS, read_csv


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
            fig.savefig(os.path.join(out, "trajectory.png"), dpi=110); plt.close(fig); made.append("trajectory.png")
            fig, ax = plt.subplots(figsize=(7, 4))
            for n in names:
                m = cols["rock"] == n
                ax.plot(cols["t"][m], cols["vz"][m], label=f"{n} v_z")
                ax.plot(cols["t"][m], cols["vy"][m], label=f"{n} v_y")
            ax.set_xlabel("t [s]"); ax.set_ylabel("velocity [m/s]"); ax.grid(True); ax.legend()
            fig.savefig(os.path.join(out, "velocity.png"), dpi=110); plt.close(fig); made.append("velocity.png")
            fig, ax = plt.subplots(figsize=(7, 4))
            for n in names:
                m = cols["rock"] == n
                for c in ("wx", "wy", "wz"):
                    ax.plot(cols["t"][m], cols[c][m], label=f"{n} {c}")
            ax.set_xlabel("t [s]"); ax.set_ylabel("angular velocity [rad/s]"); ax.grid(True); ax.legend()
            fig.savefig(os.path.join(out, "angular_velocity.png"), dpi=110); plt.close(fig)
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
            fig.savefig(os.path.join(out, "rope_forces.png"), dpi=110); plt.close(fig); made.append("rope_forces.png")
    ep = os.path.join(out, "energy.csv")
    if os.path.exists(ep):
        e = read_csv(ep)
        if e["t"]:
            fig, ax = plt.subplots(figsize=(7, 4))
            for k, v in e.items():
                if k in ENERGY_COLUMNS[1:]:
                    ax.plot(e["t"], v, label=k)
            ax.set_xlabel("t [s]"); ax.set_ylabel("energy [J]"); ax.grid(True); ax.legend(fontsize=7)
            fig.savefig(os.path.join(out, "energy.png"), dpi=110); plt.close(fig); made.append("energy.png")
    made += energy_budget(out)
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
    fig.savefig(os.path.join(out, "energy_budget.png"), dpi=110); plt.close(fig)
    return ["energy_budget.png"]
