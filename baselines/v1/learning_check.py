"""The learning check of a change to the SAC update that alters its numerics: do its runs learn like fp32's?

A lever of issue 21 that is not bit-identical (the products on another BLAS, bf16 operands, ...) must
leave the learning the same. The check compares the candidate runs (the issue asks for 3 seeds of
100k-step 3-bar v1 tracking, trained with the change) with the committed fp32 runs of the same
algorithm in the v1 grid (`baselines/v1/runs/ALGO-tracking-3bar-sSEED-300k`, seeds 0-4, their first
STEPS steps), on three scores per run:

* training return: the mean return of the training episodes that end within the first STEPS steps;
* late training return: the same over the episodes that end in the last fifth of those steps;
* nominal approach: the run's policy at STEPS on the nominal suite's tracking cells (100 episodes,
  pooled), read from `RESULTS/nominal-tracking-only-NAME-at-STEPk.json` (NAME: the run folder's name),
  which `tbench eval POLICY --suite nominal --task tracking --out FILE` writes, POLICY being
  RUN/policy.pt for a run of STEPS steps and RUN/snapshots/policy-STEP.pt for a longer one (the
  reference runs' files are committed in results/). Without that file the score is left out.

A score passes when the candidates' mean lies inside the reference seeds' range (lowest to highest:
"within the seed spread"). Outside it, the score differs when the two sets of seeds are also apart
(a two-sided exact Mann-Whitney p below 0.05: with 3 seeds against 5 only a complete separation,
p = 2/56), and is unclear otherwise: train more candidate seeds. The change is consistent with the
reference when every score passes. How often that misleads, simulated for normal scores, 3 candidate
seeds against 5 reference ones: drawn from the same distribution, a score's mean falls outside the
range 18 % of the time (unclear or differs) and the seeds are apart 3.7 % (differs); shifted by one
seed standard deviation the mean falls outside 44 % of the time, by two 83 %. On the committed runs
(`--reference g-sac-2`, seeds 0-2 of the others as candidates): TD3 and PPO differ on all three
scores, M-SAC passes both training returns and is unclear on the nominal approach (0.312 against
0.326-0.450, p 0.071), G-SAC-1 passes all three, G-SAC-3 is unclear on two (above the range).

Usage: .venv/bin/python baselines/v1/learning_check.py RUN [RUN ...] [--reference ALGO] [--steps N] [--results DIR]
Exit status 0 when the candidates are consistent with the reference, 1 when a score differs or is unclear.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from statistics import fmean

import pandas as pd
from scipy.stats import mannwhitneyu

sys.path.insert(0, str(Path(__file__).resolve().parent))
from grid_table import ALGOS, ROOT
from seed_stats import score

from tensegrity_bench.plots import run_algo

RUNS = ROOT / "baselines" / "v1" / "runs"
P_MIN = 0.05  # a two-sided Mann-Whitney p below this: the candidates differ


@dataclass(frozen=True)
class Run:
    """One training run's scores at the check's step."""

    name: str
    algo: str  # as the policy files name it: g-sac-2, m-sac, ...
    seed: int
    scores: dict[str, float]  # score name -> value; the nominal approach only where its file exists


def load(run: Path, steps: int, results: Path) -> Run:
    """A v1 3-bar tracking run's scores over its first ``steps`` steps; a folder that is not one is a one-line error."""
    try:
        config = json.loads((run / "config.json").read_text())
        curve = pd.read_csv(run / "curve.csv")
    except (OSError, ValueError) as err:
        raise SystemExit(f"{run}: expected a training run folder (config.json, curve.csv): {err}") from None
    kind = (config.get("task"), config.get("version", 0), config.get("bars"), config.get("task_kwargs") or {})
    if kind != ("tracking", 1, 3, {}):
        raise SystemExit(f"{run}: expected a 3-bar v1 tracking run with the task's defaults, got {kind[:3]}")
    episodes = curve.dropna(subset=["episodic_return"])
    if episodes.empty or int(curve["step"].max()) < steps:
        trained = int(curve["step"].max()) if len(curve) else 0
        raise SystemExit(f"{run}: trained to {trained:,} steps, expected at least {steps:,}")
    ended = episodes[episodes["step"] <= steps]
    late = ended[ended["step"] > steps - steps // 5]
    scores = {
        "training return": float(ended["episodic_return"].mean()),
        "late training return": float(late["episodic_return"].mean()),
    }
    nominal = results / f"nominal-tracking-only-{run.name}-at-{steps // 1000}k.json"
    if nominal.is_file():
        scores["nominal approach"] = score("tracking", json.loads(nominal.read_text()))
    return Run(run.name, run_algo(config), int(config["seed"]), scores)


@dataclass(frozen=True)
class Verdict:
    """One score: the candidates against the reference seeds."""

    name: str
    candidates: list[float]
    reference: list[float]

    @property
    def inside(self) -> bool:
        return min(self.reference) <= fmean(self.candidates) <= max(self.reference)

    @property
    def p(self) -> float:
        return float(mannwhitneyu(self.candidates, self.reference, alternative="two-sided").pvalue)

    @property
    def outcome(self) -> str:
        """passes (mean inside the range), differs (outside, seeds apart) or unclear (outside, not apart)."""
        if self.inside:
            return "passes"
        return "differs" if self.p < P_MIN else "unclear"


def check(candidates: list[Run], reference: list[Run]) -> tuple[list[Verdict], list[str]]:
    """A verdict per score both sides have for every run, and the scores left out (some run lacks them)."""
    names = list(reference[0].scores) if reference else []
    everyone = candidates + reference
    kept = [n for n in names if all(n in r.scores for r in everyone)]
    verdicts = [Verdict(n, [r.scores[n] for r in candidates], [r.scores[n] for r in reference]) for n in kept]
    return verdicts, [n for n in names if n not in kept]


def report(candidates: list[Run], reference: list[Run], steps: int) -> tuple[str, bool]:
    """The check's printout and whether the candidates pass."""
    verdicts, missing = check(candidates, reference)
    ref = reference[0].algo
    lines = [
        f"learning check at {steps // 1000}k steps: {', '.join(r.name for r in candidates)} against "
        f"{ALGOS.get(ref, ref)} seeds {', '.join(str(r.seed) for r in reference)} (fp32 reference)"
    ]
    for v in verdicts:
        lines.append(
            f"  {v.name}: candidates {' / '.join(f'{x:.3f}' for x in v.candidates)} (mean {fmean(v.candidates):.3f}); "
            f"reference {min(v.reference):.3f} to {max(v.reference):.3f} (mean {fmean(v.reference):.3f}); "
            f"mean {'inside' if v.inside else 'outside'} the reference range, two-sided Mann-Whitney p {v.p:.3f}: "
            f"{v.outcome}"
        )
    for name in missing:
        lines.append(
            f"  {name}: left out, not scored for every run (`tbench eval RUN/policy.pt --suite nominal --task "
            f"tracking --out RESULTS/nominal-tracking-only-NAME-at-{steps // 1000}k.json`, see --help)"
        )
    outcomes = {v.outcome for v in verdicts}
    verdict = next((o for o in ("differs", "unclear") if o in outcomes), "passes")
    lines.append(
        {
            "passes": "verdict: consistent with the reference",
            "differs": "verdict: differs from the reference",
            "unclear": "verdict: unclear (a mean outside the reference range, the seeds not apart): train more seeds",
        }[verdict]
    )
    return "\n".join(lines), verdict == "passes"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="the candidate runs' folders (config.json, curve.csv)")
    parser.add_argument(
        "--reference", choices=ALGOS, help="the grid algorithm compared with (default: the candidates')"
    )
    parser.add_argument("--steps", type=int, default=100_000, help="env steps the check covers (default 100000)")
    parser.add_argument("--results", type=Path, default=ROOT / "results", help="the candidates' nominal results files")
    args = parser.parse_args()
    if args.steps < 10_000 or args.steps % 1000:
        raise SystemExit(f"--steps: expected a multiple of 1000 of at least 10000, got {args.steps}")
    candidates = [load(run, args.steps, args.results) for run in args.runs]
    algos = {r.algo for r in candidates}
    if len(algos) != 1:
        raise SystemExit(f"expected candidate runs of one algorithm, got {', '.join(sorted(algos))}")
    algo = args.reference or algos.pop()
    chosen = {run.resolve() for run in args.runs}  # a grid run checked against its own seeds is not its reference
    folders = [run for run in sorted(RUNS.glob(f"{algo}-tracking-3bar-s*-300k")) if run.resolve() not in chosen]
    if len(folders) < 2:
        raise SystemExit(f"expected at least 2 committed {algo} tracking runs in {RUNS}, found {len(folders)}")
    reference = [load(run, args.steps, ROOT / "results") for run in folders]
    text, ok = report(candidates, reference, args.steps)
    print(text)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
