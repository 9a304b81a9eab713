"""``tbench bench`` (training speed, side by side) and ``tbench bench-env`` (env overhead over MuJoCo)."""

from __future__ import annotations

import json
from typing import Annotated

import typer
from rich import box
from rich.console import Console
from rich.table import Table

from tensegrity_bench.bench.env_overhead import EnvOverhead, measure
from tensegrity_bench.cli.errors import UserError
from tensegrity_bench.envs import ENV_IDS
from tensegrity_bench.provenance import cpu_label


def bench_env(
    bars: Annotated[list[int] | None, typer.Option("--bars", help="Bar counts to measure; repeatable.")] = None,
    env_ids: Annotated[
        list[str] | None, typer.Option("--env", help="Env ids; repeatable (default: Tracking-v1 and Tracking-v0).")
    ] = None,
    steps: Annotated[int, typer.Option(help="Control steps per side and round (one episode).")] = 500,
    rounds: Annotated[int, typer.Option(help="Rounds (episodes, lockstep blocks); the median round counts.")] = 9,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")] = False,
) -> None:
    """Measure the env's overhead over raw MuJoCo (same model and substeps, same trajectory).

    On v1 models the raw side includes the motors' torque-speed limit (physics), and the table
    gives that limit's share of the raw step; with several ids the last column compares each
    env step's cost with the first id's at the same bars and observation.
    """
    env_ids = env_ids or ["tbench/Tracking-v1", "tbench/Tracking-v0"]
    for env_id in env_ids:
        if env_id not in ENV_IDS:
            raise UserError(f"--env must be one of {', '.join(ENV_IDS)}, got {env_id!r}")
    if steps < 1 or rounds < 1:
        raise UserError(f"--steps and --rounds must be >= 1, got {steps} and {rounds}")
    results = [
        measure(env_id, n, mode, steps, rounds)
        for n in (bars or [3, 5])
        for mode in ("flat", "graph")
        for env_id in env_ids
    ]
    first = {(r.bars, r.obs_mode): r for r in reversed(results) if r.env_id == env_ids[0]}

    def cost_vs_first(r: EnvOverhead) -> float:
        return first[(r.bars, r.obs_mode)].env_steps_per_s / r.env_steps_per_s

    if as_json:
        typer.echo(
            json.dumps(
                [
                    {
                        **r.__dict__,
                        "overhead": r.overhead,
                        "limit_share": r.limit_share,
                        "cost_vs_first": cost_vs_first(r),
                    }
                    for r in results
                ]
            )
        )
        return
    table = Table(
        title=f"control steps/s, median of {rounds} x {steps} (goal: overhead <= 10 %)",
        caption=f"raw: MuJoCo (+ the torque-speed limit on v1); limit: its share of raw; cost: vs {env_ids[0]}",
        box=box.SIMPLE_HEAD,
    )
    for col in ("env", "N", "obs", "raw", "env", "overhead", "limit", "same", "cost"):
        table.add_column(col, justify="right")
    for r in results:
        table.add_row(
            r.env_id.removeprefix("tbench/"),
            str(r.bars),
            r.obs_mode,
            f"{r.raw_steps_per_s:,.0f}",
            f"{r.env_steps_per_s:,.0f}",
            f"{100 * r.overhead:+.1f} %",
            "-" if r.limit_share is None else f"{100 * r.limit_share:.0f} %",
            "yes" if r.same_trajectory else "NO",
            f"{cost_vs_first(r):.2f}x",
        )
    Console().print(table)


def bench(
    steps: Annotated[int, typer.Option(help="Timed env steps per side (after a 300-step warm-up).")] = 500,
    threads: Annotated[int, typer.Option(help="Torch threads (and numpy's BLAS threads in its floor).")] = 2,
    device: Annotated[
        str, typer.Option(help="Where the training sides run: cpu or cuda[:N] (floor and inference: the CPU).")
    ] = "cpu",
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")] = False,
) -> None:
    """Training steps/s of G-SAC-2 (fast vs naive actor) and M-SAC vs SB3 SAC, side by side in this run.

    With them M-SAC and G-SAC-2 with --compile and G-SAC-2 with --matmul onednn, where they run. Also one G-SAC-2
    update against its matmul floor (the update's own matrix products replayed alone at their
    shapes, on torch's BLAS, on numpy's and on oneDNN where it runs), the policy file's single-observation
    inference p50 against its own products alone, both on the CPU, and the G-SAC-2 and M-SAC updates
    against their autograd reference (the same bits).
    """
    from tensegrity_bench.baselines.device import check_device
    from tensegrity_bench.bench.training import measure

    if steps < 1 or threads < 1:
        raise UserError(f"--steps and --threads must be >= 1, got {steps} and {threads}")
    try:
        device = check_device(device)
    except ValueError as err:
        raise UserError(str(err)) from None
    result = measure(steps, threads, device)
    if as_json:
        typer.echo(json.dumps(result))
        return
    table = Table(
        title=f"training speed on {device}, 3-bar tracking, batch 128, UTD 1, {threads} threads, {steps} steps each"
    )
    table.add_column("figure")
    table.add_column("value", justify="right")
    table.add_column("goal / note", justify="right")
    rows = [
        ("G-SAC-2 steps/s", f"{result['gsac2_steps_per_s']:.1f}", ""),
        ("G-SAC-2 without the compiled block", f"{result['gsac2_unfused_steps_per_s']:.1f}", ""),
        ("G-SAC-2 naive edge-MLP steps/s", f"{result['gsac2_naive_steps_per_s']:.1f}", ""),
        ("  ratio G-SAC-2 / without the block", f"{result['gsac2_vs_unfused']:.2f}x", ""),
        ("  ratio G-SAC-2 / naive", f"{result['gsac2_vs_naive']:.2f}x", ""),
        ("M-SAC steps/s", f"{result['msac_steps_per_s']:.1f}", ""),
        ("SB3 SAC steps/s", f"{result['sb3_sac_steps_per_s']:.1f}", ""),
        ("  ratio G-SAC-2 / SB3 SAC", f"{result['gsac2_vs_sb3_sac']:.2f}x", ">= 1x"),
        (
            "  at most, the update at its floor",
            f"{result['gsac2_vs_sb3_sac_at_floor']:.2f}x",
            f"{result['gsac2_vs_sb3_sac_at_floor_bf16']:.2f}x with bf16; env step {result['env_step_ms']:.2f} ms",
        ),
        ("  ratio M-SAC / SB3 SAC", f"{result['msac_vs_sb3_sac']:.2f}x", ">= 3x"),
        (
            "  M-SAC compiled (--compile) / SB3 SAC",
            "-" if result["msac_compiled_vs_sb3_sac"] is None else f"{result['msac_compiled_vs_sb3_sac']:.2f}x",
            "not here (CPU, C++ compiler)"
            if result["msac_compiled_vs_msac"] is None
            else f"{result['msac_compiled_vs_msac']:.2f}x eager M-SAC; other bits",
        ),
        (
            "  G-SAC-2 compiled (--compile) / SB3 SAC",
            "-" if result["gsac2_compiled_vs_sb3_sac"] is None else f"{result['gsac2_compiled_vs_sb3_sac']:.2f}x",
            "not here (CPU, C++ compiler)"
            if result["gsac2_compiled_vs_gsac2"] is None
            else f"{result['gsac2_compiled_vs_gsac2']:.2f}x eager G-SAC-2; other bits",
        ),
        (
            "  G-SAC-2 on oneDNN (--matmul onednn) / SB3 SAC",
            "-" if result["gsac2_onednn_vs_sb3_sac"] is None else f"{result['gsac2_onednn_vs_sb3_sac']:.2f}x",
            "not here (needs AVX-512)"
            if result["gsac2_onednn_vs_gsac2"] is None
            else f"{result['gsac2_onednn_vs_gsac2']:.2f}x on the BLAS; other bits",
        ),
        ("G-SAC-2 update (median)", f"{result['gsac2_update_ms']:.2f} ms", ""),
        (
            f"  its {result['gsac2_update_matmuls']} matmuls alone",
            f"{result['gsac2_matmul_floor_ms']:.2f} ms",
            f"{result['gsac2_update_matmul_gflop']:.3f} GFLOP at {result['gemm_gflop_per_s']:.0f} GFLOP/s",
        ),
        ("  ratio update / matmul floor", f"{result['gsac2_update_vs_floor']:.2f}x", "<= 1.5x"),
        (
            "  the compiled update (--compile) / floor",
            "-"
            if result["gsac2_compiled_update_vs_floor"] is None
            else f"{result['gsac2_compiled_update_vs_floor']:.2f}x",
            "not here (CPU, C++ compiler)"
            if result["gsac2_compiled_update_ms"] is None
            else f"{result['gsac2_compiled_update_ms']:.2f} ms; other bits",
        ),
        (
            "  the same matmuls inside updates",
            f"{result['gsac2_matmul_in_update_ms']:.2f} ms",
            f"{result['gsac2_matmul_in_update_vs_floor']:.2f}x their time alone",
        ),
        (
            "  its matmuls with bf16 operands",
            f"{result['gsac2_matmul_floor_bf16_ms']:.2f} ms",
            f"{result['gsac2_floor_fp32_vs_bf16']:.2f}x faster than fp32 (not used)",
        ),
        (
            f"  its matmuls on numpy's BLAS ({result['numpy_blas']})",
            f"{result['gsac2_matmul_floor_numpy_ms']:.2f} ms",
            f"torch's ({result['torch_blas']}) {result['gsac2_floor_torch_vs_numpy']:.2f}x its time; "
            f"at most {result['gsac2_vs_sb3_sac_at_floor_numpy']:.2f}x SB3 SAC at it",
        ),
        (
            "  its matmuls on oneDNN (--matmul onednn)",
            "-"
            if result["gsac2_matmul_floor_onednn_ms"] is None
            else f"{result['gsac2_matmul_floor_onednn_ms']:.2f} ms",
            "not here"
            if result["gsac2_floor_blas_vs_onednn"] is None
            else f"torch's BLAS {result['gsac2_floor_blas_vs_onednn']:.2f}x its time; "
            f"at most {result['gsac2_vs_sb3_sac_at_floor_onednn']:.2f}x SB3 SAC at it",
        ),
        ("G-SAC-2 update, hand-written", f"{result['gsac2_hand_update_ms']:.2f} ms", ""),
        ("  autograd's, interleaved", f"{result['gsac2_autograd_update_ms']:.2f} ms", "same bits"),
        ("  ratio autograd / hand-written", f"{result['gsac2_vs_autograd']:.2f}x", ""),
        ("M-SAC update, hand-written", f"{result['msac_hand_update_ms']:.2f} ms", ""),
        ("  autograd's, interleaved", f"{result['msac_autograd_update_ms']:.2f} ms", "same bits"),
        ("  ratio autograd / hand-written", f"{result['msac_vs_autograd']:.2f}x", ""),
        ("G-SAC-2 inference p50 (1 obs)", f"{result['inference_p50_us']:.0f} us", "<= 100 us"),
        ("  the same policy as ONNX", f"{result['inference_onnx_p50_us']:.0f} us", "ONNX Runtime, 1 thread"),
        (
            "  the same file, native runtime",
            f"{result['inference_native_p50_us']:.0f} us",
            f"eval --native; |a - TorchScript's| <= {result['inference_native_max_abs_diff']:.1e}",
        ),
        (
            f"  its {result['inference_matmuls']} matmuls alone",
            f"{result['inference_matmul_floor_us']:.0f} us",
            f"p50 {result['inference_vs_floor']:.2f}x this floor",
        ),
    ]
    for row in rows:
        table.add_row(*row)
    Console().print(table)
    info = result["machine"]
    typer.echo(f"machine: {cpu_label(info)}, {info['cores']} logical cores, {' '.join(info['isa']) or 'no AVX2'}")


def bench_eval(
    suite: Annotated[
        str, typer.Option(help="Suite whose cells are timed (3-bar suites need no other policy).")
    ] = "nominal",
    episodes: Annotated[int, typer.Option(help="Episodes per cell.")] = 32,
    steps: Annotated[int, typer.Option(help="Control steps per episode.")] = 250,
    workers: Annotated[int, typer.Option(help="Worker processes beside this one.")] = 1,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")] = False,
) -> None:
    """Evaluation throughput against the raw MuJoCo bound for the same episodes, as a ratio."""
    from tensegrity_bench.bench.eval_throughput import measure as measure_eval

    if episodes < 1 or steps < 1 or workers < 0:
        raise UserError(f"--episodes and --steps must be >= 1 and --workers >= 0, got {episodes}, {steps}, {workers}")
    if suite not in ("nominal", "robustness"):
        raise UserError(f"--suite must be nominal or robustness (one flat 3-bar policy), got {suite!r}")
    r = measure_eval(suite, episodes, steps, workers)
    if as_json:
        typer.echo(json.dumps({**r.__dict__, "ratio": r.ratio}))
        return
    table = Table(title=f"eval throughput, {r.suite}: {r.control_steps} control steps, {r.workers} + 1 processes")
    table.add_column("eval steps/s", justify="right")
    table.add_column("raw mj_step bound", justify="right")
    table.add_column("ratio", justify="right")
    table.add_column("goal", justify="right")
    table.add_column("same episodes", justify="right")
    table.add_row(
        f"{r.eval_steps_per_s:,.0f}",
        f"{r.raw_bound_steps_per_s:,.0f}",
        f"{r.ratio:.2f}",
        ">= 0.8",
        "yes" if r.same_episodes else "NO",
    )
    Console().print(table)
