"""Training-speed benchmark: G-SAC-2 (fused, torch-only and naive actor), M-SAC, Stable-Baselines3 SAC.

The hand-written gradients of the SAC update against its autograd reference
(``SACAgent.update_reference``, the same bits): G-SAC-2's and M-SAC's median update times, the two
updates interleaved on the same batches.

Every side runs the same env (3-bar Tracking-v1, flat observations) with the same settings (batch 128,
one update per env step, 2 x 128 networks) in this one process, after an untimed warm-up that
fills its replay buffer past the first updates. The sides run interleaved, in blocks taken in turn
(``_interleaved``), so that the machine's drift falls on all of them alike: the figures that matter
are the ratios; absolute steps/s drift with the machine's load.

The matmul floor of a G-SAC-2 update: every matrix product one update runs (forward and backward,
recorded at the dispatcher with their shapes, strides and dtypes) is replayed on its own, and the
floor is the sum of their median times, so ``gsac2_update_vs_floor`` = measured update time / the
time this machine's GEMM kernels need for the same products alone. The same products timed as they
run inside updates (``gsac2_matmul_in_update_ms``) split that ratio: how much of the gap is the
products themselves running slower amid the update's other work, and how much is that other work. Where
``--compile`` runs, the compiled update is timed beside the eager one (blocks taken in turn, the
same batches) against the same floor (``gsac2_compiled_update_vs_floor``).

The same floor bounds the SB3 goal: a G-SAC-2 step costs at least its env step (``env_step_ms``,
timed inside the G-SAC-2 loop: ``step`` and any ``reset``) plus its update's products, so
``gsac2_vs_sb3_sac_at_floor`` (and ``_bf16``, with bf16 operands) is the most ``gsac2_vs_sb3_sac``
can be on this machine with everything else (inference, replay, the rest of the update) free. It
takes SB3's rate from the interleaved loops and the floor from the replay after them, so drift
between those two phases of the run moves it.

That floor is torch's BLAS's (MKL in the CPU wheel). The same products replayed through numpy's
BLAS (OpenBLAS in numpy's wheels), limited to the same threads, give ``gsac2_matmul_floor_numpy_ms``
and ``gsac2_vs_sb3_sac_at_floor_numpy``: whether a floor that rules a goal out is this machine's or
this BLAS's.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from statistics import median
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from threadpoolctl import threadpool_limits
from torch.utils._python_dispatch import TorchDispatchMode

from tensegrity_bench.baselines import matmul
from tensegrity_bench.baselines.matmul import Matmul
from tensegrity_bench.baselines.replay import ReplayBuffer
from tensegrity_bench.baselines.sac import SACAgent, SACConfig, check_compile, export
from tensegrity_bench.bench import machine

ENV_ID = "tbench/Tracking-v1"  # the default task; every side steps it
WARMUP_STEPS = 300
ROUNDS = 10  # blocks per training side, interleaved (see _interleaved)
INFERENCE_SAMPLES = 1000


class _SACLoop:
    """One side's training loop (act, env step, store, one update), run in blocks of steps.

    ``seconds`` is the loop's wall time so far, ``env_seconds`` its env's part (``step`` and any
    ``reset``); the warm-up (filling the buffer past the first updates) is not counted.
    """

    def __init__(
        self,
        algo: str,
        steps: int,
        naive: bool = False,
        fused: bool = True,
        device: str = "cpu",
        compile: bool = False,
        products: Matmul = "blas",
    ) -> None:
        self.env = gym.make(ENV_ID, bars=3)
        config = SACConfig(algo=algo, device=device, compile=compile, matmul=products)
        self.agent = SACAgent(config, self.env, naive=naive)
        if algo == "g-sac":
            actor: Any = self.agent.actor
            actor.actor.fused &= fused
        self.buffer = ReplayBuffer.for_env(WARMUP_STEPS + steps + 1, self.env)
        self.rng = np.random.default_rng(0)
        self.obs = self.env.reset(seed=0)[0]
        self.env_seconds = 0.0
        self._steps(WARMUP_STEPS)
        self.env_seconds = self.seconds = 0.0

    def run(self, n: int) -> None:
        start = time.perf_counter()
        self._steps(n)
        self.seconds += time.perf_counter() - start

    def _steps(self, n: int) -> None:
        with matmul.products(self.agent.config.matmul):  # as sac.train runs its loop
            self._run_steps(n)

    def _run_steps(self, n: int) -> None:
        env, buffer = self.env, self.buffer
        for _ in range(n):
            action = self.agent.act(self.obs, deterministic=False)
            start = time.perf_counter()
            next_obs, reward, terminated, truncated, _ = env.step(action)
            obs_after = env.reset()[0] if terminated or truncated else next_obs
            self.env_seconds += time.perf_counter() - start
            buffer.add(self.obs, action, float(reward), next_obs, terminated)
            self.obs = obs_after
            if buffer.size >= 256:
                self.agent.update(buffer.sample(128, self.rng))


class _SB3Loop:
    """Stable-Baselines3 SAC with the same settings, its ``learn`` continued in blocks of steps."""

    def __init__(self, device: str = "cpu") -> None:
        from stable_baselines3 import SAC

        self.model = SAC(
            "MlpPolicy",
            gym.make(ENV_ID, bars=3),
            learning_rate=3e-4,
            batch_size=128,
            learning_starts=256,
            train_freq=1,
            gradient_steps=1,
            policy_kwargs={"net_arch": [128, 128]},
            seed=0,
            verbose=0,
            device=device,
        )
        self.model.learn(WARMUP_STEPS)
        self.seconds = 0.0

    def run(self, n: int) -> None:
        start = time.perf_counter()
        self.model.learn(n, reset_num_timesteps=False)
        self.seconds += time.perf_counter() - start


def _interleaved(sides: dict[str, Any], steps: int) -> dict[str, float]:
    """Steps/s of each side, ``steps`` each, run in ROUNDS blocks taken in turn.

    Each round runs one block of every side, the order rotated by one each round, so drift in the
    machine's speed (these VMs swing by 2x within minutes) falls on every side alike.
    """
    blocks = [steps // ROUNDS + (k < steps % ROUNDS) for k in range(ROUNDS)]
    for k, n in enumerate(b for b in blocks if b):
        for name in _in_turn(list(sides), k):
            sides[name].run(n)
    return {name: steps / side.seconds for name, side in sides.items()}


def _in_turn(names: list[str], k: int) -> list[str]:
    """``names`` rotated by ``k``: round k's order, so that each goes first in turn."""
    return names[k % len(names) :] + names[: k % len(names)]


MATMULS = {"mm", "addmm", "bmm", "baddbmm"}  # aten ops (overload packet names) counted as matrix products


class _RecordMatmuls(TorchDispatchMode):
    """Records every matrix product dispatched while active: (op, args) with the tensors kept.

    ``seconds`` sums the wall time of those products as they ran, in place, amid the update's other
    work (the replay times each alone, its operands warm in cache).
    """

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple[Any, tuple[Any, ...], dict[str, Any]]] = []
        self.seconds = 0.0

    def __torch_dispatch__(self, func: Any, types: Any, args: tuple = (), kwargs: dict | None = None) -> Any:
        kwargs = kwargs or {}
        if func.overloadpacket.__name__ not in MATMULS:
            return func(*args, **kwargs)
        self.calls.append((func, args, kwargs))
        start = time.perf_counter()
        out = func(*args, **kwargs)
        self.seconds += time.perf_counter() - start
        return out


def _operands(func: Any, args: tuple[Any, ...]) -> tuple[Any, Any, Any]:
    """A recorded product's (added term or None, left factor, right factor): addmm and baddbmm lead with the term."""
    if func.overloadpacket.__name__ in ("mm", "bmm"):
        return None, args[0], args[1]
    return args[0], args[1], args[2]


def _matmul_flop(func: Any, args: tuple[Any, ...]) -> float:
    _, a, b = _operands(func, args)
    batch = a.shape[0] if a.dim() == 3 else 1
    return 2.0 * batch * a.shape[-2] * a.shape[-1] * b.shape[-1]


def _numpy_product(func: Any, args: tuple[Any, ...]) -> Callable[[], np.ndarray]:
    """A recorded product as numpy's BLAS runs it: ``np.matmul`` of the same operands (the same
    memory, shapes and strides) into a preallocated output, plus addmm's and baddbmm's added term."""
    term, left, right = _operands(func, args)
    a, b = left.detach().numpy(), right.detach().numpy()
    added = None if term is None else term.detach().numpy()
    out = np.empty((*a.shape[:-1], b.shape[-1]), dtype=a.dtype)

    def run() -> np.ndarray:
        np.matmul(a, b, out=out)
        if added is not None:
            np.add(out, added, out=out)
        return out

    return run


def _blas_names() -> dict[str, str]:
    """The BLAS libraries torch's and numpy's matrix products run on ("mkl", "scipy-openblas 0.3.31" ...)."""
    torch_blas = re.search(r"BLAS_INFO=(\w+)", torch.__config__.show())
    config: Any = np.show_config(mode="dicts")  # numpy >= 1.26: the build configuration as a dict
    numpy_blas = config.get("Build Dependencies", {}).get("blas", {})
    return {
        "torch_blas": torch_blas.group(1) if torch_blas else "unknown",
        "numpy_blas": f"{numpy_blas.get('name', 'unknown')} {numpy_blas.get('version', '')}".strip(),
    }


def _random_transitions(env: gym.Env) -> ReplayBuffer:
    """A buffer of WARMUP_STEPS transitions under uniform random actions: the timed updates' batches."""
    buffer = ReplayBuffer.for_env(WARMUP_STEPS, env)
    obs, _ = env.reset(seed=0)
    for _ in range(WARMUP_STEPS):
        action = env.action_space.sample()
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.add(obs, action, float(reward), next_obs, terminated)
        obs = env.reset()[0] if terminated or truncated else next_obs
    return buffer


def _update_floor(steps: int, threads: int, onednn: bool, compiled: bool) -> dict[str, Any]:
    """One G-SAC-2 update's measured time against the time of its own matrix products alone
    (``onednn``: also replayed on oneDNN; ``compiled``: the compiled update timed too, in blocks
    taken in turn with the eager one on the same batches, against the same floor)."""
    env = gym.make(ENV_ID, bars=3)
    agent = SACAgent(SACConfig(algo="g-sac"), env)
    agents = {"eager": agent}
    if compiled:
        agents["compiled"] = SACAgent(SACConfig(algo="g-sac", compile=True), env)
    buffer = _random_transitions(env)
    rng = np.random.default_rng(0)
    batches = [buffer.sample(128, rng) for _ in range(steps)]
    for each in agents.values():  # the compiled one compiles here
        for batch in batches[:20]:
            each.update(batch)
    times: dict[str, list[float]] = {name: [] for name in agents}
    block = max(1, steps // ROUNDS)
    for k, first in enumerate(range(0, steps, block)):
        for name in _in_turn(list(agents), k):
            for batch in batches[first : first + block]:
                start = time.perf_counter()
                agents[name].update(batch)
                times[name].append(time.perf_counter() - start)
    del agents
    in_place = []  # each update's matmul seconds, timed as they ran
    for batch in batches[: max(10, steps // 10)]:
        with _RecordMatmuls() as record:
            agent.update(batch)
        in_place.append(record.seconds)
    samples = max(20, steps // 10)  # timed replays of each product
    floor = _replay(record.calls, samples)
    flop = sum(_matmul_flop(func, args) for func, args, _ in record.calls)
    update = median(times["eager"])
    on_compiled = dict.fromkeys(("gsac2_compiled_update_ms", "gsac2_compiled_update_vs_floor"))
    if compiled:
        on_compiled = {
            "gsac2_compiled_update_ms": 1e3 * median(times["compiled"]),
            "gsac2_compiled_update_vs_floor": median(times["compiled"]) / floor,
        }
    # what bf16 matmuls would buy (the update does not use them: they change the numerics)
    bf16 = [(func, tuple(_bf16(a) for a in args), kwargs) for func, args, kwargs in record.calls]
    floor_bf16 = _replay(bf16, samples)
    with threadpool_limits(limits=threads, user_api="blas"):
        floor_numpy = _replay([(_numpy_product(func, args), (), {}) for func, args, _ in record.calls], samples)
    on_onednn: dict[str, float | None] = dict.fromkeys(("gsac2_matmul_floor_onednn_ms", "gsac2_floor_blas_vs_onednn"))
    if onednn:
        with matmul.products("onednn"):
            floor_onednn = _replay(record.calls, samples)
        on_onednn = {
            "gsac2_matmul_floor_onednn_ms": 1e3 * floor_onednn,
            "gsac2_floor_blas_vs_onednn": floor / floor_onednn,
        }
    return {
        "gsac2_update_ms": 1e3 * update,
        "gsac2_update_matmuls": len(record.calls),
        "gsac2_update_matmul_gflop": flop / 1e9,
        "gsac2_matmul_floor_ms": 1e3 * floor,
        "gsac2_matmul_in_update_ms": 1e3 * median(in_place),
        "gsac2_matmul_in_update_vs_floor": median(in_place) / floor,
        "gemm_gflop_per_s": flop / floor / 1e9,
        "gsac2_update_vs_floor": update / floor,
        "gsac2_matmul_floor_bf16_ms": 1e3 * floor_bf16,
        "gsac2_floor_fp32_vs_bf16": floor / floor_bf16,
        "gsac2_matmul_floor_numpy_ms": 1e3 * floor_numpy,
        "gsac2_floor_torch_vs_numpy": floor / floor_numpy,
        **on_onednn,
        **on_compiled,
        **_blas_names(),
    }


def _compiles(device: str) -> bool:
    """Whether ``check_compile`` lets the SAC update compile on ``device`` here."""
    try:
        check_compile("g-sac", device)
    except ValueError:
        return False
    return True


def _onednn_here() -> bool:
    """Whether ``matmul.check`` lets the update's products run on oneDNN on this CPU."""
    try:
        matmul.check("onednn", "cpu")
    except ValueError:
        return False
    return True


def _bf16(x: Any) -> Any:
    return x.bfloat16() if isinstance(x, torch.Tensor) and x.is_floating_point() else x


def _replay(calls: list[tuple[Any, tuple[Any, ...], dict[str, Any]]], samples: int) -> float:
    """Seconds of the recorded products replayed one by one: the sum of each one's median time."""
    total = 0.0
    for func, args, kwargs in calls:
        func(*args, **kwargs)
        times = []
        for _ in range(samples):
            start = time.perf_counter()
            func(*args, **kwargs)
            times.append(time.perf_counter() - start)
        total += median(times)
    return total


def _vs_autograd(algo: str, key: str, updates: int, device: str) -> dict[str, float]:
    """The update's median time against the autograd reference's, one after the other on the same batches.

    Two agents from one seed, each update of one followed by the same update of the other (the same
    bits), so the machine's drift falls on both sides alike; 10 untimed updates first.
    """
    env = gym.make(ENV_ID, bars=3)
    agents = []
    for _ in range(2):
        torch.manual_seed(0)
        agents.append(SACAgent(SACConfig(algo=algo, device=device), env))
    hand, reference = agents[0].update, agents[1].update_reference
    buffer = _random_transitions(env)
    rng = np.random.default_rng(0)
    times: tuple[list[float], list[float]] = ([], [])
    for k in range(10 + updates):
        batch = buffer.sample(128, rng)
        for update, samples in ((hand, times[0]), (reference, times[1])):
            start = time.perf_counter()
            update(batch)
            if device != "cpu":
                torch.cuda.synchronize()
            if k >= 10:
                samples.append(time.perf_counter() - start)
    ms, ms_reference = 1e3 * median(times[0]), 1e3 * median(times[1])
    return {
        f"{key}_hand_update_ms": ms,
        f"{key}_autograd_update_ms": ms_reference,
        f"{key}_vs_autograd": ms_reference / ms,
    }


def _inference_p50_us() -> dict[str, float]:
    """p50 of one G-SAC-2 policy-file call on a single observation (what a robot runs per step).

    Both formats of the same policy, through ``Policy.act`` as ``tbench eval`` calls it: the
    TorchScript file and its ONNX file (ONNX Runtime, one thread); and the TorchScript file in the
    native runtime (``Policy(path, native=True)``, as ``tbench hw eval --native`` runs it), with its
    largest difference from the TorchScript action on the same observation. Beside them the file's
    floor: its own matrix products (the edge-MLP on every edge, as the file computes it) replayed
    alone, each at its median; the dispatch mode cannot see inside TorchScript, so they are
    recorded from the same forward in eager PyTorch.
    """
    import tempfile
    from pathlib import Path

    from tensegrity_bench.baselines.sac import export_onnx
    from tensegrity_bench.policy import Policy

    env = gym.make(ENV_ID, bars=3, obs_mode="graph")
    agent = SACAgent(SACConfig(algo="g-sac"), gym.make(ENV_ID, bars=3))
    obs, _ = env.reset(seed=0)
    batch = {k: v[None] for k, v in obs.items()}
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        pt = export(agent, Path(tmp) / "p.pt", "bench")
        files = {
            "pt": (pt, False),
            "onnx": (export_onnx(agent, Path(tmp) / "p.onnx", "bench"), False),
            "native": (pt, True),
        }
        actions = {}
        for kind, (path, native) in files.items():
            policy = Policy(path, native=native)
            policy.bind(env)
            actions[kind] = policy.act(batch)
            times = []
            for k in range(INFERENCE_SAMPLES + 50):
                start = time.perf_counter()
                policy.act(batch)
                if k >= 50:
                    times.append(time.perf_counter() - start)
            out[kind] = float(np.median(times) * 1e6)
    base: Any = env.unwrapped
    graph = (torch.as_tensor(base.edge_index), torch.as_tensor(base.active_edges))
    with torch.no_grad(), _RecordMatmuls() as record:  # under inference_mode the mode sees no products
        agent.policy_nn()(torch.from_numpy(batch["nodes"]), torch.from_numpy(batch["edges"]), *graph)
    with torch.inference_mode():  # as Policy.act runs them
        floor = 1e6 * _replay(record.calls, INFERENCE_SAMPLES)
    return {
        "inference_p50_us": out["pt"],
        "inference_onnx_p50_us": out["onnx"],
        "inference_native_p50_us": out["native"],
        "inference_native_max_abs_diff": float(np.abs(actions["native"] - actions["pt"]).max()),
        "inference_matmuls": len(record.calls),
        "inference_matmul_floor_us": floor,
        "inference_vs_floor": out["pt"] / floor,
    }


def measure(steps: int = 500, threads: int = 2, device: str = "cpu") -> dict[str, Any]:
    """All figures of ``tbench bench`` (keys as in its --json output).

    ``device`` is where the training sides run (every side on the same one); the matmul floor
    and the policy-file inference are CPU figures whatever it is. M-SAC's and G-SAC-2's compiled
    updates (``SACConfig.compile``, other bits) are a sixth and a seventh side where they run (the
    CPU, a C++ compiler; they compile in the warm-up), and G-SAC-2 with its products on oneDNN
    (``SACConfig.matmul``, other bits) an eighth where ``matmul.check`` allows it (the CPU, AVX-512,
    no rounding to bf16), beside the floor's replay on oneDNN; elsewhere their keys are None.
    """
    torch.set_num_threads(threads)
    sides: dict[str, Any] = {
        "gsac2": _SACLoop("g-sac", steps, device=device),
        "gsac2_unfused": _SACLoop("g-sac", steps, fused=False, device=device),
        "gsac2_naive": _SACLoop("g-sac", steps, naive=True, device=device),
        "msac": _SACLoop("m-sac", steps, device=device),
        "sb3_sac": _SB3Loop(device),
    }
    if _compiles(device):
        sides["msac_compiled"] = _SACLoop("m-sac", steps, device=device, compile=True)
        sides["gsac2_compiled"] = _SACLoop("g-sac", steps, device=device, compile=True)
    onednn = _onednn_here()  # the floor's oneDNN replay is a CPU figure whatever the device
    if device == "cpu" and onednn:
        sides["gsac2_onednn"] = _SACLoop("g-sac", steps, products="onednn")
    out: dict[str, Any] = {f"{name}_steps_per_s": rate for name, rate in _interleaved(sides, steps).items()}
    out["env_step_ms"] = 1e3 * sides["gsac2"].env_seconds / steps
    del sides
    out.update(_update_floor(steps, threads, onednn, _compiles("cpu")))  # a CPU figure, as the floor
    out.update(_vs_autograd("g-sac", "gsac2", max(20, steps // 5), device))
    out.update(_vs_autograd("m-sac", "msac", steps, device))
    torch.set_num_threads(1)
    out.update(_inference_p50_us())
    torch.set_num_threads(threads)
    out["gsac2_vs_naive"] = out["gsac2_steps_per_s"] / out["gsac2_naive_steps_per_s"]
    out["gsac2_vs_unfused"] = out["gsac2_steps_per_s"] / out["gsac2_unfused_steps_per_s"]
    out["gsac2_vs_sb3_sac"] = out["gsac2_steps_per_s"] / out["sb3_sac_steps_per_s"]
    out["msac_vs_sb3_sac"] = out["msac_steps_per_s"] / out["sb3_sac_steps_per_s"]
    compiled = out.setdefault("msac_compiled_steps_per_s", None)
    out["msac_compiled_vs_sb3_sac"] = None if compiled is None else compiled / out["sb3_sac_steps_per_s"]
    out["msac_compiled_vs_msac"] = None if compiled is None else compiled / out["msac_steps_per_s"]
    g_compiled = out.setdefault("gsac2_compiled_steps_per_s", None)
    out["gsac2_compiled_vs_sb3_sac"] = None if g_compiled is None else g_compiled / out["sb3_sac_steps_per_s"]
    out["gsac2_compiled_vs_gsac2"] = None if g_compiled is None else g_compiled / out["gsac2_steps_per_s"]
    on_dnn = out.setdefault("gsac2_onednn_steps_per_s", None)
    out["gsac2_onednn_vs_sb3_sac"] = None if on_dnn is None else on_dnn / out["sb3_sac_steps_per_s"]
    out["gsac2_onednn_vs_gsac2"] = None if on_dnn is None else on_dnn / out["gsac2_steps_per_s"]
    # the most gsac2_vs_sb3_sac can be here with the update's matmuls at their floor and all else free
    for key in ("", "_bf16", "_numpy", "_onednn"):
        floor = out[f"gsac2_matmul_floor{key}_ms"]
        at_floor = None if floor is None else 1e3 / (out["env_step_ms"] + floor) / out["sb3_sac_steps_per_s"]
        out[f"gsac2_vs_sb3_sac_at_floor{key}"] = at_floor
    out["steps"], out["threads"], out["device"] = steps, threads, device
    out["machine"] = machine()
    return out
