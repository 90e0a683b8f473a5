"""``apomdp solve``, ``apomdp convert`` and ``apomdp info``: the general POMDP tool."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from apomdp.cli.argtypes import float_in, int_at_least, int_in
from apomdp.cli.blas import preload_linalg
from apomdp.cli.output import notice, strict_json
from apomdp.cli.verbs import summary
from apomdp.errors import ValidationError
from apomdp.formats.files import check_not_input, check_output_file, write_text_atomic
from apomdp.formats.pomdp_file import PomdpFile, read_pomdp, write_pomdp
from apomdp.policies.files import write_policy
from apomdp.problem.model import TabularPOMDP
from apomdp.problem.sparse_model import SparsePOMDP
from apomdp.simulation.pomdp_rollout import (
    MAX_SEED,
    MAX_SIMULATION_CELLS,
    MAX_SIMULATION_WORK,
    check_simulation,
    evaluate_policy,
)
from apomdp.solvers.qmdp import QMDPSolver

if TYPE_CHECKING:
    from apomdp.solvers.sarsop import BoundsRecord, SARSOPResult

SOLVE_SOLVERS = ("sarsop", "qmdp", "pbvi")
#: Why a solve's numbers can fail to be finite (the reader refuses value bounds that overflow).
OVERFLOW_HINT = "the rewards are too large for floating point: rescale them"

#: ``apomdp solve``'s default time limit in seconds (``--timeout``). The solvers also stop by
#: themselves when their bounds stall; this bounds the time of a solve that keeps improving
#: slowly.
DEFAULT_SOLVE_TIMEOUT = 300.0


class _ProgressLine:
    """Root bounds on stderr: one rewritten line on a terminal, a line a second otherwise."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.last = -1.0

    def __call__(self, rec: BoundsRecord) -> None:
        if self.quiet:
            return
        text = (
            f"t={rec.seconds:7.2f}s  lower={rec.lower:.6f}  upper={rec.upper:.6f}  "
            f"gap={rec.upper - rec.lower:.3g}  alphas={rec.alpha_vectors}  beliefs={rec.beliefs}"
        )
        if self.tty:
            sys.stderr.write("\r" + text)
            sys.stderr.flush()
        elif rec.seconds - self.last >= 1.0:
            self.last = rec.seconds
            sys.stderr.write(text + "\n")

    def close(self) -> None:
        if self.tty and not self.quiet:
            sys.stderr.write("\n")


def _blind_values(model: TabularPOMDP | SparsePOMDP) -> np.ndarray:
    """The always-``a`` policies' values ``(A, S)``: ``(I - gamma T_a)^-1 R_a`` (a sparse LU
    for a sparse model)."""
    r = model.rewards.T
    if isinstance(model, TabularPOMDP):
        eye = np.eye(model.n_states)
        return np.stack([np.linalg.solve(eye - model.discount * model.transitions[a], r[a])
                         for a in range(model.n_actions)])  # fmt: skip
    from scipy.sparse import csc_matrix, identity
    from scipy.sparse.linalg import spsolve

    n = model.n_states
    out = []
    for a in range(model.n_actions):
        ptr, idx, val = model.action_rows(a)
        t_a = csc_matrix((val, (np.repeat(np.arange(n), np.diff(ptr)), idx)), shape=(n, n))
        out.append(spsolve(csc_matrix(identity(n) - model.discount * t_a), r[a]))
    return np.stack(out)


def _qmdp(model: TabularPOMDP | SparsePOMDP, precision: float) -> SARSOPResult:
    """QMDP as a bounds result: its value at b0 is an upper bound; the blind bound is below.

    It is one computation whose bounds cannot improve: it stops ``"converged"`` if they meet
    within ``precision``, ``"stalled"`` otherwise.
    """
    from apomdp.solvers.sarsop import BoundsRecord, SARSOPResult

    if not 0.0 <= model.discount < 1.0:
        raise ValidationError(
            "discount",
            f"is {model.discount}; QMDP solves discounted infinite-horizon problems and needs "
            "0 <= discount < 1",
        )
    t0 = time.perf_counter()
    res = QMDPSolver().solve(model)
    upper = float(res.policy.value(model.b0))
    # blind policy (always one action) values: a valid lower bound
    blind = _blind_values(model)
    lower = float((blind @ model.b0).max())
    secs = time.perf_counter() - t0
    rec = BoundsRecord(secs, lower, upper, res.policy.n_vectors, 1, int(res.mdp.iterations))
    converged = upper - lower <= precision
    return SARSOPResult(
        res.policy, lower, upper, secs, rec.iterations, 0, (rec,), model.b0[None, :],
        np.asarray(res.mdp.q), converged, "converged" if converged else "stalled",
    )  # fmt: skip


def cmd_solve(args: argparse.Namespace) -> int:
    """Solve a ``.pomdp`` file and print the bounds (and optionally simulate the policy)."""
    preload_linalg()
    from apomdp.solvers.pbvi import PBVISolver
    from apomdp.solvers.sarsop import SARSOPSolver

    if args.policy_out:  # before the work: a path that cannot be written fails now
        check_output_file(args.policy_out, "--policy-out")
        check_not_input(args.policy_out, "--policy-out", {"file": args.file})
    pf = read_pomdp(args.file)
    model = pf.model
    if args.simulate and model.discount < 1.0:  # (discount 1: the solver's message below)
        try:
            check_simulation(model, args.simulate, args.seed)
        except ValidationError as e:
            raise ValidationError(f"--{e.field}", e.message) from None
    line = _ProgressLine(args.quiet or (args.json and not sys.stderr.isatty()))
    if args.solver in ("sarsop", "pbvi"):
        from apomdp.solvers.sarsop import compile_kernels

        # only this solver's kernels; each one numba has to compile is announced on stderr
        compile_kernels(None if args.quiet else notice("solve"), args.solver)
    if args.solver == "sarsop":
        sarsop = SARSOPSolver(precision=args.precision, timeout=args.timeout)
        res = sarsop.solve(model, progress=line)
    elif args.solver == "pbvi":
        pbvi = PBVISolver(precision=args.precision, timeout=args.timeout)
        res = pbvi.solve(model, progress=line)
    else:
        res = _qmdp(model, args.precision)
    line.close()
    bounds = {"lower": res.lower, "upper": res.upper, "gap": res.upper - res.lower}
    for key, value in bounds.items():
        if not math.isfinite(value):
            raise ValidationError(key, f"is {value}, not a finite number ({OVERFLOW_HINT})")
    out: dict[str, Any] = {
        "file": str(args.file),
        "solver": args.solver,
        "states": model.n_states,
        "actions": model.n_actions,
        "observations": model.n_observations,
        "discount": model.discount,
        "lower": res.lower,
        "upper": res.upper,
        "gap": res.upper - res.lower,
        "precision": args.precision,
        "converged": bool(res.converged),
        "stopped": res.stopped,
        "seconds": res.seconds,
        "alpha_vectors": res.policy.n_vectors,
        "beliefs": int(res.beliefs.shape[0]),
        "iterations": res.iterations,
        "backups": res.backups,
    }
    if args.simulate:
        ev = evaluate_policy(model, res.policy, args.simulate, seed=args.seed)
        out["simulated_return"] = [ev.mean, ev.ci95]
        out["simulation_horizon"] = ev.horizon
        for key, value in (("simulated_return", ev.mean), ("simulated_return.ci95", ev.ci95)):
            if not math.isfinite(value):
                raise ValidationError(key, f"is {value}, not a finite number ({OVERFLOW_HINT})")
    if args.policy_out:
        write_policy(res.policy, args.policy_out)
        out["policy_out"] = str(args.policy_out)
    if args.json:
        print(strict_json(out, OVERFLOW_HINT))
        return 0
    print(
        f"{Path(args.file).name}: {model.n_states} states, {model.n_actions} actions, "
        f"{model.n_observations} observations, discount {model.discount:g}"
    )
    print(f"solver     {args.solver}")
    print(f"lower      {res.lower:.6f}")
    print(f"upper      {res.upper:.6f}")
    print(
        f"gap        {res.upper - res.lower:.6g} (target {args.precision:g}; "
        f"{'reached' if out['converged'] else 'not reached'})"
    )
    print(f"stopped    {res.stopped}")
    print(f"time       {res.seconds:.3f} s, {res.iterations} iterations, {res.backups} backups")
    print(f"policy     {res.policy.n_vectors} alpha vectors, {res.beliefs.shape[0]} beliefs")
    if args.simulate:
        print(
            f"simulated  {out['simulated_return'][0]:.4f} ± {out['simulated_return'][1]:.4f} "
            f"(95% CI, {args.simulate} runs, horizon {out['simulation_horizon']})"
        )
    if args.policy_out:
        print(f"written    {args.policy_out}")
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    """Read a ``.pomdp`` file, validate it and write it in canonical form."""
    check_output_file(args.output, "output")  # before reading: fail fast, write nothing
    check_not_input(args.output, "output", {"input": args.input})
    pf = read_pomdp(args.input)
    text = write_pomdp(pf.model)
    write_text_atomic(args.output, text, "output")
    print(
        f"{args.input} -> {args.output}: {pf.model.n_states} states, "
        f"{pf.model.n_actions} actions, {pf.model.n_observations} observations"
    )
    return 0


def model_info(pf: PomdpFile) -> dict[str, Any]:
    """Sizes, discount and checks of a parsed file."""
    m = pf.model
    n_s, n_a = m.n_states, m.n_actions
    if isinstance(m, TabularPOMDP):
        t = m.transitions
        absorbing = int(sum(1 for s in range(n_s) if np.all(t[:, s, s] == 1.0)))
        density = float(np.count_nonzero(t) / t.size)
    else:  # a state is absorbing if every action's row is that state with probability 1
        rows = np.repeat(np.arange(n_a * n_s), np.diff(m.t_ptr))
        stays = np.zeros(n_a * n_s, dtype=bool)
        stays[rows[(m.t_idx == rows % n_s) & (m.t_val == 1.0)]] = True
        absorbing = int(stays.reshape(n_a, n_s).all(axis=0).sum())
        density = m.nnz / (n_a * n_s * n_s)
    return {
        "states": m.n_states,
        "actions": m.n_actions,
        "observations": m.n_observations,
        "discount": m.discount,
        "values": pf.values_kind,
        "named": {
            "states": m.state_names is not None,
            "actions": m.action_names is not None,
            "observations": m.observation_names is not None,
        },
        "start_support": int(np.count_nonzero(m.b0)),
        "reward_range": [float(m.rewards.min()), float(m.rewards.max())],
        "transition_density": density,
        "sparse": not isinstance(m, TabularPOMDP),
        "observation_density": float(np.count_nonzero(m.Z) / m.Z.size),
        "absorbing_states": absorbing,
        "discounted": m.discount < 1.0,
        "warnings": list(pf.warnings),
        "checks": "ok"
        if m.discount < 1.0
        else "discount 1: needs a finite horizon, discounted solvers refuse it",
    }


def cmd_info(args: argparse.Namespace) -> int:
    """Print what a ``.pomdp`` file holds."""
    info = model_info(read_pomdp(args.file))
    if args.json:
        print(strict_json(info))
    else:
        for k, v in info.items():
            print(f"{k:20s} {v}")
    return 0


def register(sub: Any) -> None:
    """Add the ``solve``, ``convert`` and ``info`` verbs to a subparsers object."""
    p = sub.add_parser(
        "solve",
        help=summary("solve"),
        description="Solve a POMDP in Cassandra's .pomdp format, printing the bounds on the "
        "optimal value at the initial belief as they tighten.",
    )
    p.add_argument("file", help="the .pomdp file")
    p.add_argument("--solver", default="sarsop", choices=SOLVE_SOLVERS, help="(default: sarsop)")
    p.add_argument(
        "--precision",
        type=float_in(0.0, 1e12, lo_open=True),
        default=1e-3,
        help="target gap at the initial belief (default: 0.001)",
    )
    p.add_argument(
        "--timeout",
        type=float_in(0.0, 1e7, lo_open=True),
        default=DEFAULT_SOLVE_TIMEOUT,
        help="wall-time limit in seconds (default: %(default)g; the solvers also stop by "
        "themselves once their bounds stop improving, and the output says why it stopped)",
    )
    p.add_argument(
        "--simulate",
        type=int_at_least(2),
        default=None,
        metavar="N",
        help="evaluate the policy by N simulated runs (mean ± 95%% CI); N x horizon x states "
        f"must be at most {MAX_SIMULATION_WORK:.0e} and N x (states + observations) at most "
        f"{MAX_SIMULATION_CELLS} (checked before solving) (default: no simulation)",
    )
    p.add_argument(
        "--seed",
        type=int_in(0, MAX_SEED, "2^63-1"),
        default=0,
        help="simulation seed, 0..2^63-1 (default: 0)",
    )
    p.add_argument(
        "--policy-out",
        default=None,
        metavar="P",
        help="write the policy (.policy: APPL XML; otherwise JSON) (default: not written)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser(
        "convert",
        help=summary("convert"),
        description="Read a .pomdp file, validate it and write it in canonical form (converting "
        "the output again gives the same bytes).",
    )
    p.add_argument("input", help="the .pomdp file to read")
    p.add_argument("output", help="where to write the canonical .pomdp file")
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser(
        "info",
        help=summary("info"),
        description="Print the sizes, discount and checks of a .pomdp file.",
    )
    p.add_argument("file", help="the .pomdp file")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_info)
