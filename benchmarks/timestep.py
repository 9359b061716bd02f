"""Numerical convergence of the MuJoCo plant: the paper's experiments and a Monte Carlo at several physics steps.

Run: python benchmarks/timestep.py [--draws N] [--workers N] [--controllers A,B] [--experiments X,Y] [--json FILE]
(``--show FILE``: print a written report's tables again.)

Every paper experiment (experiments/paper, on the MuJoCo robot as ``nlmpc-mj reproduce --set plant.type=mujoco``
runs them), the MuJoCo experiments (experiments/mujoco: fig. 7 and fig. 11, also with the robot's limits) and the
Monte Carlo of experiments/robustness/montecarlo.toml (its draws, its initial-pose perturbation, its pass rule; the
exponential-weight NLMPC, its base's controller, and the NLMPC with the robot's limits, unless ``--controllers``
names others) run at each variant of :data:`VARIANTS`: physics steps of 0.5, 1, 2, 4 and 8 ms with implicitfast,
the implicit and RK4 integrators at 2 ms, and a control variant, the finest step from an initial pose 1 um apart.
The finest step (0.5 ms, implicitfast) is the reference. Per variant it reports:

- each experiment's metrics (:data:`METRICS`) and their change against the reference, relative and absolute;
- the fraction of the Monte Carlo's draws whose pass/fail differs from the reference's, with its Wilson 95% interval,
  and the largest change of a draw's final position error;
- MuJoCo's contact time constant: the solref time constant of the robot's contacts with the floor (as MuJoCo combines
  the two geoms'), and the one the solver uses, max(solref[0], 2 x step) while the refsafe flag is on;
- the median wall time of a Monte Carlo trial's closed loop (results.csv's wall_time and physics_time).

A controller whose sample time follows the step (the feedback laws: controller.dt defaults to plant.timestep) would
change with it; those experiments are run with controller.dt pinned to the coarsest step, so that only the
physics changes. A step that does not divide a controller's dt (the config requires it: 0.1 s is no whole number
of 8 ms steps) is not run for that experiment, and says so.

The default (:func:`choose_default`): the coarsest implicitfast step that, with every finer one, has its pass/fail
agree with the reference on at least 99% of the draws, its integrated error within 1% of the reference's on the
nominal runs, and a contact time constant of at least twice the step (MuJoCo does not clamp it). The first two
conditions are judged on the runs within the robot's limits (a controller with ``du_max`` and
``lateral_accel_max`` set, as ``"robot"`` sets them): at the paper's bounds the robot skids and no step studied
converges a single run (the 1 um control variant alone changes verdicts and integrated errors, coarser steps
change them more and not steadily, and 0.5 ms differs from 0.25 ms: benchmarks/timestep_reference.py). For the
controllers beyond the limits the rule asks instead that the pass rate does not differ detectably (exact McNemar
test on the paired draws, p >= 0.05). The issue's rule as written, every run judged alike (``literal``), is
reported beside it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import mujoco

from nlmpc_mj import load_config
from nlmpc_mj.config.experiments import list_experiments
from nlmpc_mj.config.schema import ExperimentConfig
from nlmpc_mj.errors import ConfigError
from nlmpc_mj.plants.mujoco_plant import MujocoPlant
from nlmpc_mj.robustness.runner import executor, read_results, run_sweep, run_tasks, run_trial
from nlmpc_mj.robustness.spec import Trial, load_sweep, trial_config, trials
from nlmpc_mj.robustness.stats import mcnemar_exact, wilson_interval

ROOT = Path(__file__).resolve().parent.parent
SWEEP = ROOT / "experiments" / "robustness" / "montecarlo.toml"
RESULTS = ROOT / "benchmarks" / "results" / "timestep.json"


@dataclasses.dataclass(frozen=True)
class Variant:
    """One physics setting: a step [s] and an integrator (plant.integrator); ``nudge`` [m] added to the initial x
    makes the control variant: the same numerics, a closed loop started 1 um apart."""

    timestep: float
    integrator: str = "implicitfast"
    nudge: float = 0.0

    @property
    def label(self) -> str:
        return f"{1e3 * self.timestep:g}ms_{self.integrator}" + ("_nudged" if self.nudge else "")

    def overrides(self, initial_state: Sequence[float]) -> dict[str, Any]:
        """The keys that make this variant of a config whose initial state is ``initial_state``."""
        out: dict[str, Any] = {"plant.timestep": self.timestep, "plant.integrator": self.integrator}
        if self.nudge:
            out["initial_state"] = self.nudged(initial_state)
        return out

    def nudged(self, state: Sequence[float]) -> list[float]:
        """``state`` [x, y, theta] with x moved by the nudge."""
        return [float(state[0]) + self.nudge, *map(float, state[1:])]


VARIANTS = (
    Variant(0.0005),
    Variant(0.001),
    Variant(0.002),
    Variant(0.004),
    Variant(0.008),
    Variant(0.002, "implicit"),
    Variant(0.002, "RK4"),
    Variant(0.0005, nudge=1e-6),
)
"""The variants; the first is the reference (the finest step). The last, the reference's numerics from an initial
pose 1 um apart, measures how far the closed loop itself amplifies a tiny difference: a change of a step no
larger than that is not the step's."""
METRICS = ("integrated_error", "integrated_position_error", "final_position_error", "final_heading_error")
"""The paper experiments' metrics compared against the reference (settling_time is compared apart: it may be None)."""
AGREEMENT = 0.99
"""Fraction of draws whose pass/fail must agree with the reference's."""
INTEGRATED_RTOL = 0.01
"""Relative change of the nominal runs' integrated error allowed."""
TIMECONST_STEPS = 2.0
"""The contact time constant must be at least this many steps (MuJoCo's own advice, and its refsafe clamp)."""
RATE_P = 0.05
"""Beyond the robot's limits, a variant's pass rate agrees with the reference's unless the exact McNemar test on
the paired draws gives p below this."""


GROUPS = ("paper", "mujoco")
"""The experiment folders run: the paper's experiments (which the rule judges), and the MuJoCo experiments
(fig. 7 and fig. 11 on the robot, also with the robot's own limits), reported beside them."""


CONTROLLERS = ("nlmpc_exponential", "nlmpc_feasible")
"""The Monte Carlo's controllers (of its [controllers]): its base's NLMPC at the paper's bounds, and with the robot's
limits."""


def shipped_experiments(groups: Sequence[str] = GROUPS) -> dict[str, Path]:
    """The shipped experiments of ``groups`` (experiments/paper, experiments/mujoco), by name ("paper/fig05...")."""
    return {n: p for n, p in list_experiments().items() if group_of(n) in groups}


def paper_configs(
    path: Path, variants: Sequence[Variant], overrides: Sequence[str] = ()
) -> dict[str, ExperimentConfig | str]:
    """One experiment's configs on the MuJoCo robot, one per variant, with the same controller sample time: a
    controller.dt that follows the step is pinned to the coarsest step. A variant whose step does not divide the
    controller's dt (the config requires it: tracking's 0.1 s is no whole number of 8 ms steps) is the reason
    it is not run."""
    base = ["plant.type='mujoco'", *overrides]

    held = load_config(path, base).initial_state

    def load(variant: Variant, extra: Sequence[str] = ()) -> ExperimentConfig | str:
        items = [f"{k}={v!r}" for k, v in variant.overrides(held).items()]
        try:
            return load_config(path, [*base, *items, *extra])
        except ConfigError as exc:
            return exc.one_line()

    configs = {v.label: load(v) for v in variants}
    if len({c.controller.dt for c in configs.values() if not isinstance(c, str)}) > 1:  # dt follows the step
        coarsest = max(v.timestep for v in variants)
        configs = {v.label: load(v, [f"controller.dt={coarsest!r}"]) for v in variants}
    for cfg in configs.values():
        if not isinstance(cfg, str):
            ratio = cfg.controller.dt / cfg.plant.timestep
            assert abs(ratio - round(ratio)) < 1e-9 * ratio, (path, cfg.controller.dt, cfg.plant.timestep)
    return configs


def contact_timeconst(cfg: ExperimentConfig) -> dict[str, Any]:
    """The robot's contacts with the floor at its initial pose: the smallest solref time constant of their
    constraints (as MuJoCo combines the two geoms' solref) [s], and the one the solver uses [s]:
    max(solref[0], 2 x timestep) unless the model disables refsafe (MuJoCo's XML reference, option/flag/refsafe)."""
    plant = MujocoPlant(cfg)
    m, d = plant.model, plant.data
    consts = [float(d.contact.solref[i][0]) for i in range(d.ncon) if d.contact.solref[i][0] > 0]
    if not consts:  # no contact, or the direct (negative) solref form, which MuJoCo does not clamp
        return {"contacts": int(d.ncon), "solref_timeconst": None, "effective_timeconst": None, "clamped": False}
    own = min(consts)
    refsafe = not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_REFSAFE
    effective = max(own, 2.0 * m.opt.timestep) if refsafe else own
    return {
        "contacts": int(d.ncon),
        "solref_timeconst": own,
        "effective_timeconst": effective,
        "refsafe": bool(refsafe),
        "clamped": effective > own,
        "timeconst_over_step": own / m.opt.timestep,
    }


def relative(value: Any, reference: Any) -> float | None:
    """(value - reference) / |reference|, or None where either is missing or the reference is 0."""
    if not isinstance(value, int | float) or not isinstance(reference, int | float) or reference == 0:
        return None
    return (float(value) - float(reference)) / abs(float(reference))


def flips(reference: dict[Any, bool], rows: dict[Any, bool]) -> dict[str, Any]:
    """The draws (keys shared by both) whose pass/fail differs, as a fraction with its Wilson 95% interval, the
    exact McNemar p of the two pass rates on those paired draws, and the changed draws' keys (the trials' seeds)."""
    shared = sorted(set(reference) & set(rows), key=str)
    changed = sum(1 for k in shared if reference[k] != rows[k])
    interval = wilson_interval(changed, len(shared)) if shared else None
    return {
        "draws": len(shared),
        "changed": changed,
        "fraction": changed / len(shared) if shared else None,
        "ci95": None if interval is None else list(interval),
        "reference_passed": sum(1 for k in shared if reference[k]),
        "passed": sum(1 for k in shared if rows[k]),
        "mcnemar_p": mcnemar_exact([reference[k] for k in shared], [rows[k] for k in shared]) if shared else None,
        "flipped": [k for k in shared if reference[k] != rows[k]],
    }


def run_paper(pool: Any, configs: dict[str, dict[str, ExperimentConfig | str]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Every (experiment, variant) run on the pool through the sweep runner's run_trial: the rows, by experiment
    and variant label (a variant that cannot run: status "not run" and the config's reason)."""
    tasks = []
    keys = {}
    out: dict[str, dict[str, dict[str, Any]]] = {name: {} for name in configs}
    for name, by_variant in configs.items():
        for label, cfg in by_variant.items():
            if isinstance(cfg, str):
                out[name][label] = {"status": "not run", "error": cfg}
                continue
            index = len(tasks)
            trial = {"index": index, "controller": name, "level": label, "seed": cfg.seed, "params": {}}
            tasks.append((index, run_trial, (name, cfg, trial, None, None)))
            keys[index] = (name, label)
    for index, row in run_tasks(pool, tasks):
        name, label = keys[index]
        out[name][label] = row if isinstance(row, dict) else {"status": "crashed", "error": str(row)}
    return out


def montecarlo_sweep(variants: Sequence[Variant], draws: int, controllers: Sequence[str], overrides: dict[str, Any]):
    """The Monte Carlo sweep with one 'controller' per (controller, variant): the same draws for every variant.
    A controller whose dt follows the step (a feedback law) has it pinned to the coarsest step, as in
    :func:`paper_configs`; every dt is checked to be a whole multiple of every step."""
    sweep = load_sweep(SWEEP)
    assert sweep.config is not None
    held = sweep.config.initial_state  # a draw's own perturbed initial state is nudged in nudge_trials
    coarsest = max(v.timestep for v in variants)
    table = {}
    for c in controllers:
        own = {v.label: {**sweep.controllers[c], **overrides, **v.overrides(held)} for v in variants}
        probe = dataclasses.replace(sweep, controllers={f"{c}@{label}": t for label, t in own.items()})
        dts = {trial_config(probe, name, {}).controller.dt for name in probe.controllers}
        if len(dts) > 1:  # dt follows plant.timestep
            own = {label: {**t, "controller.dt": coarsest} for label, t in own.items()}
        for v in variants:
            probe = dataclasses.replace(sweep, controllers={"probe": own[v.label]})
            cfg = trial_config(probe, "probe", {})
            ratio = cfg.controller.dt / cfg.plant.timestep
            assert abs(ratio - round(ratio)) < 1e-9 * ratio, (c, cfg.controller.dt, cfg.plant.timestep)
            table[f"{c}@{v.label}"] = own[v.label]
    return dataclasses.replace(sweep, controllers=table, montecarlo_trials=draws)


def nudge_trials(todo: list[Trial], variants: Sequence[Variant]) -> list[Trial]:
    """The trials with the nudged variants' perturbed initial states nudged too (a draw's initial state, which the
    sweep's [replicate] perturbs, overrides the variant's own)."""
    nudges = {v.label: v for v in variants if v.nudge}
    out = []
    for trial in todo:
        variant = nudges.get(trial.controller.partition("@")[2])
        if variant is not None and "initial_state" in trial.perturbation:
            moved = {**trial.perturbation, "initial_state": variant.nudged(trial.perturbation["initial_state"])}
            trial = dataclasses.replace(trial, perturbation=moved)
        out.append(trial)
    return out


def paper_report(rows: dict[str, dict[str, dict[str, Any]]], variants: Sequence[Variant]) -> dict[str, Any]:
    """Per experiment and variant: the metrics, their changes against the reference, and the largest relative
    change of the integrated error over the experiments per variant."""
    ref = variants[0].label
    out: dict[str, Any] = {"experiments": {}, "max_abs_rel_integrated_error": {}}
    for name, by_variant in rows.items():
        entry = {}
        for v in variants:
            row = by_variant.get(v.label, {})
            r = by_variant.get(ref, {})
            entry[v.label] = {
                "status": row.get("status"),
                **{k: row.get(k) for k in (*METRICS, "settling_time", "wall_time", "physics_time")},
                "relative_change": {k: relative(row.get(k), r.get(k)) for k in METRICS},
                "absolute_change": {
                    k: (row[k] - r[k]) if isinstance(row.get(k), float) and isinstance(r.get(k), float) else None
                    for k in (*METRICS, "settling_time")
                },
            }
        out["experiments"][name] = entry
    for group in dict.fromkeys(group_of(name) for name in rows):
        members = {n: e for n, e in out["experiments"].items() if group_of(n) == group}
        worst: dict[str, Any] = {}
        for v in variants:
            changes = {n: e[v.label]["relative_change"]["integrated_error"] for n, e in members.items()}
            known = {n: abs(c) for n, c in changes.items() if c is not None}
            worst[v.label] = {
                "value": max(known.values()) if known else None,
                "experiment": max(known, key=known.__getitem__) if known else None,
                "within": sorted(n for n, c in known.items() if c <= INTEGRATED_RTOL),
                "missing": sorted(n for n, c in changes.items() if c is None),
            }
        out["max_abs_rel_integrated_error"][group] = worst
    return out


def group_of(name: str) -> str:
    """An experiment's folder: "paper" or "mujoco"."""
    return name.split("/", 1)[0]


def montecarlo_report(rows: list[dict[str, Any]], variants: Sequence[Variant], controllers: Sequence[str]):
    """Per controller and variant: pass/fail flips against the reference, the largest change of a draw's final
    position error [m], the trials that did not complete, and the median closed-loop wall and physics time [ms]."""
    by: dict[tuple[str, str], dict[int, dict[str, Any]]] = {}
    for row in rows:
        controller, _, label = str(row["controller"]).partition("@")
        by.setdefault((controller, label), {})[int(row["seed"])] = row
    out: dict[str, Any] = {}
    ref = variants[0].label
    for c in controllers:
        reference = by.get((c, ref), {})
        entry = {}
        for v in variants:
            mine = by.get((c, v.label), {})
            shared = set(reference) & set(mine)
            fpe = [
                abs(mine[s]["final_position_error"] - reference[s]["final_position_error"])
                for s in shared
                if isinstance(mine[s].get("final_position_error"), float)
                and isinstance(reference[s].get("final_position_error"), float)
            ]
            entry[v.label] = {
                **flips(
                    {s: bool(r.get("passed")) for s, r in reference.items()},
                    {s: bool(r.get("passed")) for s, r in mine.items()},
                ),
                "max_abs_change_final_position_error": max(fpe) if fpe else None,
                "median_abs_change_final_position_error": statistics.median(fpe) if fpe else None,
                "not_completed": sum(1 for r in mine.values() if r.get("status") != "completed"),
                "median_wall_time_ms": _median_ms(mine.values(), "wall_time"),
                "median_physics_time_ms": _median_ms(mine.values(), "physics_time"),
            }
        out[c] = entry
    return out


def _median_ms(rows: Any, column: str) -> float | None:
    values = [1e3 * r[column] for r in rows if isinstance(r.get(column), float)]
    return statistics.median(values) if values else None


def within_limits(cfg: ExperimentConfig | str) -> bool:
    """Whether a run's controller is bounded by the robot's own limits: its per-sample input change (du_max) and its
    lateral acceleration (lateral_accel_max, the grip) are both set, as ``"robot"`` sets them."""
    if isinstance(cfg, str):
        return False
    ctrl = cfg.controller
    return getattr(ctrl, "du_max", None) is not None and getattr(ctrl, "lateral_accel_max", None) is not None


def _verdicts(report: dict[str, Any], v: Variant, literal: bool) -> dict[str, bool]:
    """The rule's conditions for one variant. ``literal``: every draw and every paper experiment judged alike (the
    issue's rule as written); otherwise per draw and per run only those within the robot's limits, and the other
    controllers by their pass rate. A condition with nothing in its scope fails."""
    scope = report["within_limits"]
    per_draw = [c for c in report["montecarlo"] if literal or scope["montecarlo"][c]]
    by_rate = [c for c in report["montecarlo"] if c not in per_draw]
    entries = {c: report["montecarlo"][c][v.label] for c in report["montecarlo"]}
    agree = bool(per_draw) and all(
        entries[c]["fraction"] is not None and 1.0 - entries[c]["fraction"] >= AGREEMENT for c in per_draw
    )
    agree &= all(entries[c]["mcnemar_p"] is not None and entries[c]["mcnemar_p"] >= RATE_P for c in by_rate)
    experiments = report["paper"]["experiments"]
    judged = [n for n in experiments if (group_of(n) == "paper" if literal else scope["experiments"][n])]
    changes = [experiments[n][v.label]["relative_change"]["integrated_error"] for n in judged]
    integrated = bool(judged) and all(c is not None and abs(c) <= INTEGRATED_RTOL for c in changes)
    own = report["contact"][v.label]["solref_timeconst"]
    timeconst = own is not None and own >= TIMECONST_STEPS * v.timestep * (1 - 1e-12)
    return {"agreement": bool(agree), "integrated_error": bool(integrated), "contact_timeconst": bool(timeconst)}


def choose_default(report: dict[str, Any], variants: Sequence[Variant]) -> dict[str, Any]:
    """The rule over the implicitfast steps: the coarsest step that, with every finer one, has its pass/fail agree
    with the reference on at least :data:`AGREEMENT` of the draws, its nominal runs' integrated error within
    :data:`INTEGRATED_RTOL`, and a contact time constant of at least :data:`TIMECONST_STEPS` steps; the first two
    judged on the runs within the robot's limits (the other controllers' pass rates must not differ detectably:
    :data:`RATE_P`). ``literal`` is the issue's rule as written: every paper experiment and every draw judged
    alike."""
    steps = sorted((v for v in variants if v.integrator == "implicitfast" and not v.nudge), key=lambda v: v.timestep)
    out: dict[str, Any] = {}
    for key, literal in (("within_limits", False), ("literal", True)):
        verdicts = {v.label: _verdicts(report, v, literal) for v in steps}
        passing = [all(verdicts[v.label].values()) for v in steps]
        chosen = None
        for v, ok in zip(steps, passing, strict=True):  # finest first: stop at the first step that fails
            if not ok:
                break
            chosen = v.label
        out[key] = {"verdicts": verdicts, "chosen": chosen}
    return {**out["within_limits"], "literal": out["literal"]}


def study(
    variants: Sequence[Variant] = VARIANTS,
    experiments: dict[str, Path] | None = None,
    draws: int = 200,
    controllers: Sequence[str] = CONTROLLERS,
    workers: int = 2,
    overrides: Sequence[str] = (),
    mc_overrides: dict[str, Any] | None = None,
    results_dir: Path | None = None,
) -> dict[str, Any]:
    """The whole study: its report (the JSON's content).

    Args:
        variants: The physics settings; the first is the reference.
        experiments: Experiments by name, "paper/..." (which the rule judges) or "mujoco/..." (default: every
            experiment of :data:`GROUPS`).
        draws: Monte Carlo draws.
        controllers: The Monte Carlo's controllers (names of its [controllers]).
        workers: Local worker processes.
        overrides: --set items applied to every paper experiment (a test shortens them).
        mc_overrides: Keys set on every Monte Carlo trial (a test shortens them).
        results_dir: Where the Monte Carlo's results.csv goes (default: a temporary folder).
    """
    experiments = shipped_experiments() if experiments is None else experiments
    configs = {name: paper_configs(path, variants, overrides) for name, path in experiments.items()}
    sweep = montecarlo_sweep(variants, draws, controllers, mc_overrides or {})
    todo = nudge_trials(trials(sweep), variants)
    first = controllers[0]
    contact = {v.label: contact_timeconst(trial_config(sweep, f"{first}@{v.label}", {})) for v in variants}
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp, executor(workers) as pool:
        folder = results_dir or Path(tmp)
        paper_rows = run_paper(pool, configs)
        paper_wall = time.perf_counter() - start
        results = folder / "results.csv"
        results.unlink(missing_ok=True)
        run_sweep(sweep, todo, pool, results, "none")
        mc_rows = read_results(results)
    report: dict[str, Any] = {
        "variants": [dataclasses.asdict(v) | {"label": v.label} for v in variants],
        "reference": variants[0].label,
        "workers": workers,
        "draws": draws,
        "montecarlo_trials": len(todo),
        "paper_wall_s": paper_wall,
        "total_wall_s": time.perf_counter() - start,
        "controller_dt": {
            n: {lbl: c if isinstance(c, str) else c.controller.dt for lbl, c in by.items()} for n, by in configs.items()
        },
        "contact": contact,
        "paper": paper_report(paper_rows, variants),
        "montecarlo": montecarlo_report(mc_rows, variants, controllers),
    }
    ref = variants[0].label
    report["within_limits"] = {
        "experiments": {n: within_limits(by[ref]) for n, by in configs.items()},
        "montecarlo": {c: within_limits(trial_config(sweep, f"{c}@{ref}", {})) for c in controllers},
    }
    report["rule"] = choose_default(report, variants)
    return report


def _pct(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{100 * value:+.{digits}f}%"


def _worst(report: dict[str, Any], group: str, label: str) -> str:
    worst = report["paper"]["max_abs_rel_integrated_error"].get(group, {}).get(label)
    if worst is None or worst["value"] is None:
        return "-"
    members = sum(1 for n in report["paper"]["experiments"] if group_of(n) == group)
    return f"{100 * worst['value']:.3g}% ({len(worst['within'])}/{members} within 1%)"


def table(report: dict[str, Any]) -> str:
    """The printed summary: one row per variant (and Monte Carlo controller), then the rule's verdicts."""
    header = (
        f"{'variant':<26} | {'paper: max |rel d IE|':<28} | {'mujoco/: max |rel d IE|':<28} | "
        f"{'MC pass/fail flips [Wilson 95%]':<31} | {'max |d fpe| [m]':<15} | {'contact tc own / used [ms]':<26} | "
        "median wall / physics per trial [ms]"
    )
    lines = [header, "-" * len(header)]
    for v in report["variants"]:
        label = v["label"]
        c = report["contact"][label]
        tc = (
            "-"
            if c["solref_timeconst"] is None
            else f"{1e3 * c['solref_timeconst']:g} / {1e3 * c['effective_timeconst']:g}"
            + (" (clamped)" if c["clamped"] else "")
        )
        for controller, entry in report["montecarlo"].items():
            e = entry[label]
            ci = (
                ""
                if e["ci95"] is None
                else f"{100 * e['fraction']:.1f}% [{100 * e['ci95'][0]:.1f}, {100 * e['ci95'][1]:.1f}]"
            )
            flips_text = f"{e['changed']}/{e['draws']} {ci}"
            fpe = e["max_abs_change_final_position_error"]
            fpe_text = "-" if fpe is None else f"{fpe:.2e}"
            wall = e["median_wall_time_ms"]
            wall_text = "-" if wall is None else f"{wall:.1f} / {e['median_physics_time_ms']:.1f}"
            name = label if len(report["montecarlo"]) == 1 else f"{label} {controller}"
            lines.append(
                f"{name:<26} | {_worst(report, 'paper', label):<28} | {_worst(report, 'mujoco', label):<28} | "
                f"{flips_text:<31} | {fpe_text:<15} | {tc:<26} | {wall_text}"
            )
    rule = report["rule"]
    if "within_limits" not in report:  # written before the rule was scoped to the robot's limits
        return "\n".join([*lines, "", f"rule (every run judged alike): chosen {rule['chosen']}"])
    scope = report["within_limits"]
    limited = [n for n, ok in {**scope["experiments"], **scope["montecarlo"]}.items() if ok]
    for title, verdicts in (
        (
            "rule (the coarsest implicitfast step that, with every finer one, has pass/fail agreeing on >= 99% of the "
            "draws and the nominal "
            "runs' integrated error within 1%, both within the robot's limits: " + ", ".join(limited) + "; "
            "the other controllers' pass rates agreeing, McNemar p >= 0.05; a contact time constant >= 2 x step):",
            rule,
        ),
        ("the rule with every paper experiment and draw judged alike:", rule["literal"]),
    ):
        lines += ["", title]
        for label, verdict in verdicts["verdicts"].items():
            lines.append(f"  {label}: " + ", ".join(f"{k} {'ok' if ok else 'FAILS'}" for k, ok in verdict.items()))
        lines.append(f"  chosen: {verdicts['chosen']}")
    return "\n".join(lines)


def _cell(entry: dict[str, Any]) -> str:
    if entry["status"] == "not run":
        return "not run (dt)"
    return _pct(entry["relative_change"]["integrated_error"], 2)


def per_experiment(report: dict[str, Any]) -> str:
    """The relative change of every experiment's integrated error against the reference, per variant."""
    labels = [v["label"] for v in report["variants"][1:]]
    ref = report["reference"]
    widths = [max(18, len(lbl) + 2) for lbl in labels]
    lines = [
        f"{'experiment':<46}{'IE ' + ref:>20}" + "".join(f"{lbl:>{w}}" for lbl, w in zip(labels, widths, strict=True))
    ]
    for name, entry in report["paper"]["experiments"].items():
        value = entry[ref]["integrated_error"]
        first = "-" if value is None else f"{value:.4g}"
        cells = "".join(f"{_cell(entry[lbl]):>{w}}" for lbl, w in zip(labels, widths, strict=True))
        lines.append(f"{name:<46}{first:>20}" + cells)
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=200, help="Monte Carlo draws")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--controllers", default=",".join(CONTROLLERS), help="the Monte Carlo's controllers, comma separated"
    )
    parser.add_argument(
        "--experiments", help="experiments by name (paper/..., mujoco/...), comma separated (default: all of both)"
    )
    parser.add_argument("--json", type=Path, default=RESULTS, help="write the report to this file")
    parser.add_argument("--show", type=Path, help="print the tables of a report written before, run nothing")
    args = parser.parse_args()
    if args.show is not None:
        shown = json.loads(args.show.read_text())
        print(per_experiment(shown) + "\n\n" + table(shown))
        return
    found = shipped_experiments()
    chosen = found if args.experiments is None else {n: found[n] for n in args.experiments.split(",")}
    report = study(experiments=chosen, draws=args.draws, controllers=args.controllers.split(","), workers=args.workers)
    print(per_experiment(report))
    print()
    print(table(report))
    print(
        f"\nwall time: {report['total_wall_s']:.0f} s on {args.workers} workers ({report['montecarlo_trials']} Monte "
        f"Carlo trials; the paper's experiments {report['paper_wall_s']:.0f} s)"
    )
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
