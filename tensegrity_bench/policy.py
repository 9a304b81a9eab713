"""The policy file: a TorchScript module plus a ``tbench.json`` extra file. Any framework can write one.

``tbench.json`` = {"format": 1, "obs_mode": "flat" | "graph", "task": the task trained on, or "any"
for a policy made to play every primitive, "bars": N trained on, "algo": ..., "name": ..., "version":
the task version trained on (absent: 0, files before v1)}. ``tbench eval`` plays a policy only on
cells of its own task unless told otherwise (``--policy TASK=FILE``, ``--any-task``).

* flat: ``forward(obs: Tensor[B, D]) -> Tensor[B, A]``, D and A those of the env at ``bars``;
* graph: ``forward(nodes: Tensor[B, V, 8], edges: Tensor[B, E, 4], edge_index: Tensor[2, E] (int64),
  active_edges: Tensor[A] (int64)) -> Tensor[B, A]``, with the env's graph observation and static
  graph (``env.unwrapped.edge_index`` / ``active_edges``), so one file runs on any N.

Actions are in [-1, 1], float32. Helpers here save a ``torch.nn.Module`` or a Stable-Baselines3
model in this format and load and check any such file.

torch deprecates torch.jit; TorchScript stays this project's PyTorch format while torch ships it
(see :func:`torchscript`), and every file ``tbench train`` writes has an ONNX twin
(:mod:`tensegrity_bench.onnx_policy`), the format to move to.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import warnings
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tensegrity_bench.atomic import atomic_path
from tensegrity_bench.provenance import sha256_of

POLICY_FORMAT = 1
OBS_MODES = ("flat", "graph")
META_FILE = "tbench.json"

ANY_TASK = "any"  # metadata task of a policy made for every primitive


class PolicyError(ValueError):
    """A policy file that cannot be used, with a one-line reason."""


@dataclass(frozen=True)
class PolicyMeta:
    """The ``tbench.json`` record of a policy file."""

    obs_mode: str
    task: str
    bars: int
    algo: str
    name: str
    format: int = POLICY_FORMAT
    version: int = 0  # task version trained on (tbench/<Task>-v<version>); files before v1 lack it: 0
    morphology: str = ""  # SHA-256 digest of the morphology trained on (tensegrity_bench.generator.cache); "" unknown

    @classmethod
    def from_json(cls, text: str, source: str) -> PolicyMeta:
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as err:
            raise PolicyError(f"{source}: tbench.json is not valid JSON ({err.msg})") from None
        if not isinstance(raw, dict):
            raise PolicyError(f"{source}: tbench.json must be a JSON object")
        missing = [k for k in ("format", "obs_mode", "task", "bars", "algo", "name") if k not in raw]
        if missing:
            raise PolicyError(f"{source}: tbench.json lacks {', '.join(missing)}")
        if raw["format"] != POLICY_FORMAT:
            raise PolicyError(f"{source}: tbench.json format must be {POLICY_FORMAT}, got {raw['format']!r}")
        if raw["obs_mode"] not in OBS_MODES:
            raise PolicyError(f"{source}: obs_mode must be 'flat' or 'graph', got {raw['obs_mode']!r}")
        if isinstance(raw["bars"], bool) or not isinstance(raw["bars"], int) or raw["bars"] < 3:
            raise PolicyError(f"{source}: bars must be a whole number >= 3, got {raw['bars']!r}")
        for key in ("task", "algo", "name"):
            if not isinstance(raw[key], str):
                raise PolicyError(f"{source}: {key} must be a string, got {raw[key]!r}")
        version, morphology = raw.get("version", 0), raw.get("morphology", "")
        if isinstance(version, bool) or not isinstance(version, int) or version < 0:
            raise PolicyError(f"{source}: version must be a whole number >= 0, got {version!r}")
        if not isinstance(morphology, str):
            raise PolicyError(f"{source}: morphology must be a digest string, got {morphology!r}")
        fields = (raw["obs_mode"], raw["task"], raw["bars"], raw["algo"], raw["name"], raw["format"])
        return cls(*fields, version, morphology)


@contextlib.contextmanager
def torchscript() -> Iterator[None]:
    """Call torch.jit (script, trace, save, load) without torch's notice that torch.jit is deprecated.

    Why TorchScript is kept, measured on a 2-core Xeon with one torch thread for one observation of
    the committed G-SAC-2 tracking policy: TorchScript 109 us p50, torch.export's successor
    (``ExportedProgram.module()``) 314 us, ONNX Runtime 81 us. The successor would make evaluation
    ~3x slower, so files stay TorchScript until torch drops it, and ONNX (written beside every
    policy file) is the way out. Only the notices naming ``torch.jit`` are silenced; any other
    warning shows.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"`torch\.jit\.\w+` is deprecated", category=DeprecationWarning)
        yield


def _tensor(x: Any) -> torch.Tensor:
    """A float32 tensor sharing memory with ``x`` where it already is a float32 array."""
    if isinstance(x, np.ndarray) and x.dtype == np.float32:
        return torch.from_numpy(x)
    return torch.as_tensor(x, dtype=torch.float32)


class Policy:
    """A loaded, checked policy file (TorchScript, or ONNX for ``.onnx``); ``act`` maps observations to actions.

    ``native=True`` runs a G-SAC or M-SAC TorchScript file in the native runtime
    (:mod:`tensegrity_bench.native_policy`: compiled loops, no torch per call; the same actions to
    float rounding, not bit for bit); ``runtime`` says which runs it.
    """

    def __init__(self, path: str | os.PathLike[str], native: bool = False) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise PolicyError(f"policy file {self.path} does not exist")
        self.sha256 = sha256_of(self.path)
        self._graph: tuple[torch.Tensor, torch.Tensor] | None = None
        self._onnx: Any = None
        self._native: Any = None
        if self.path.suffix == ".onnx":
            if native:
                raise PolicyError(f"{self.path.name}: the native runtime reads TorchScript policy files, not ONNX")
            self._load_onnx()
            return
        extra = {META_FILE: ""}
        try:
            with torchscript():
                self.module = torch.jit.load(str(self.path), map_location="cpu", _extra_files=extra)
        except Exception:  # torch raises RuntimeError or ValueError with multi-line C++ traces
            raise PolicyError(f"{self.path} is not a TorchScript file (save it with torch.jit.save)") from None
        if not extra[META_FILE]:
            raise PolicyError(f"{self.path} has no tbench.json extra file (see `tensegrity_bench.policy`)")
        self.meta = PolicyMeta.from_json(extra[META_FILE], str(self.path))
        self.module.eval()
        for param in self.module.parameters():  # no autograd graph is ever recorded: no no_grad() per call
            param.requires_grad_(False)
        if native:
            from tensegrity_bench.native_policy import NativePolicy, NativePolicyError

            try:
                self._native = NativePolicy(
                    self.module.state_dict(), self.meta.obs_mode, self.meta.algo, self.path.name
                )
            except NativePolicyError as err:
                raise PolicyError(str(err)) from None

    @property
    def runtime(self) -> str:
        """What computes the actions: "torchscript", "onnxruntime" or "native"."""
        return "native" if self._native is not None else "onnxruntime" if self._onnx is not None else "torchscript"

    def _load_onnx(self) -> None:
        from tensegrity_bench.onnx_policy import META_KEY, OnnxPolicyError, OnnxRunner

        try:
            runner = OnnxRunner(self.path)
        except OnnxPolicyError as err:
            raise PolicyError(str(err)) from None
        if not runner.meta_json:
            raise PolicyError(f"{self.path} has no tbench metadata (ONNX metadata_props key {META_KEY!r})")
        self.meta = PolicyMeta.from_json(runner.meta_json, str(self.path))
        try:
            runner.check_names(self.meta.obs_mode)
        except OnnxPolicyError as err:
            raise PolicyError(str(err)) from None
        self._onnx, self.module = runner, None

    def bind(self, env: Any) -> None:
        """Check that this policy fits ``env`` (a TensegrityEnv) and remember its static graph."""
        base = env.unwrapped
        if self.meta.obs_mode == "flat" and base.bars != self.meta.bars:
            raise PolicyError(
                f"{self.path.name} is a flat policy for {self.meta.bars} bars; it cannot act on {base.bars} bars "
                "(only graph policies transfer across morphologies)"
            )
        if base.obs_mode != self.meta.obs_mode:
            raise PolicyError(f"{self.path.name} needs obs_mode {self.meta.obs_mode!r}, the env has {base.obs_mode!r}")
        self._graph = (torch.as_tensor(base.edge_index), torch.as_tensor(base.active_edges))
        self._n_act = int(base.action_space.shape[0])
        if self._native is not None and self.meta.obs_mode == "graph":
            self._native.bind(np.asarray(base.edge_index), np.asarray(base.active_edges))

    def _feeds(self, obs: Any) -> dict[str, np.ndarray]:
        """The ONNX inputs of an observation batch (named as in tensegrity_bench.onnx_policy)."""
        if self.meta.obs_mode == "flat":
            return {"obs": np.asarray(obs, dtype=np.float32)}
        assert self._graph is not None
        return {
            "nodes": np.asarray(obs["nodes"], dtype=np.float32),
            "edges": np.asarray(obs["edges"], dtype=np.float32),
            "edge_index": self._graph[0].numpy().astype(np.int64, copy=False),
            "active_edges": self._graph[1].numpy().astype(np.int64, copy=False),
        }

    def act(self, obs: Any) -> np.ndarray:
        """Actions [B, A] for a batch of observations (flat [B, D] or graph dict of [B, ...]).

        Raises:
            PolicyError: wrong output shape or values outside [-1, 1] (NaN is returned as is, for the
                caller to flag the episode).
        """
        if self._graph is None:
            raise PolicyError("call bind(env) before act()")
        try:
            if self._native is not None:
                out = self._native(obs)
            elif self._onnx is not None:
                out = self._onnx(self._feeds(obs))
            elif self.meta.obs_mode == "flat":
                with torch.inference_mode():  # no autograd bookkeeping at all: ~8 % off one G-SAC-2 call
                    out = self.module(_tensor(obs)).numpy()
            else:
                with torch.inference_mode():
                    out = self.module(_tensor(obs["nodes"]), _tensor(obs["edges"]), *self._graph).numpy()
            actions = np.asarray(out, dtype=np.float32)
        except Exception as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise PolicyError(f"{self.path.name} failed on the env's observation: {first}") from None
        batch = len(obs) if self.meta.obs_mode == "flat" else len(obs["nodes"])
        if actions.shape != (batch, self._n_act):
            raise PolicyError(
                f"{self.path.name} returned actions of shape {actions.shape}, expected ({batch}, {self._n_act})"
            )
        if not (np.abs(actions) <= 1.0 + 1e-6).all():  # one pass when all is well; NaN lands here too
            finite = np.isfinite(actions)
            if np.any(np.abs(actions[finite]) > 1.0 + 1e-6):
                raise PolicyError(
                    f"{self.path.name} returned actions outside [-1, 1] (max |a| = {np.abs(actions[finite]).max():.3g})"
                )
        return actions

    def act_one(self, obs: Any) -> np.ndarray:
        """The action [A] for one observation (flat [D] or a graph dict of per-observation arrays)."""
        batch = {k: v[None] for k, v in obs.items()} if isinstance(obs, dict) else obs[None]
        return self.act(batch)[0]


def save_policy(
    module: torch.nn.Module | torch.jit.ScriptModule,
    path: str | os.PathLike[str],
    meta: PolicyMeta,
    example: Any = None,
) -> Path:
    """Save ``module`` (scripted, or traced on ``example`` if scripting fails) as a policy file, atomically."""
    if meta.obs_mode not in OBS_MODES:
        raise PolicyError(f"obs_mode must be 'flat' or 'graph', got {meta.obs_mode!r}")
    if isinstance(module, torch.jit.ScriptModule):
        scripted = module
    else:
        module = module.eval()
        with torchscript():
            try:
                scripted = torch.jit.script(module)
            except Exception:
                if example is None:
                    raise
                scripted = torch.jit.trace(module, example)
    # Saved to memory first: torch names the archive's folder after the file it writes, and the
    # temporary file's random name would make the same policy differ in its bytes.
    data = io.BytesIO()
    with torchscript():
        torch.jit.save(scripted, data, _extra_files={META_FILE: json.dumps(asdict(meta), sort_keys=True)})
    out = Path(path)
    with atomic_path(out) as tmp:
        tmp.write_bytes(data.getvalue())
    return out


class _SB3Deterministic(torch.nn.Module):
    """A Stable-Baselines3 policy's deterministic action, clamped to [-1, 1]."""

    def __init__(self, policy: Any) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.clamp(self.policy._predict(obs, deterministic=True), -1.0, 1.0)


def export_sb3(
    model: Any, path: str | os.PathLike[str], task: str, bars: int, name: str, version: int = 0, morphology: str = ""
) -> Path:
    """Export a Stable-Baselines3 model trained on a flat tbench env as a policy file (traced).

    ``version`` is the task version and ``morphology`` the digest of the model it was trained on.
    """
    policy, device = model.policy, model.policy.device
    dim = int(np.prod(model.observation_space.shape))
    example = torch.zeros(2, dim)
    meta = PolicyMeta("flat", task, bars, type(model).__name__.lower(), name, version=version, morphology=morphology)
    try:  # traced and saved on the CPU, then back where the model trains (SB3 policies refuse deepcopy)
        with torch.no_grad(), torchscript():
            traced = torch.jit.trace(_SB3Deterministic(policy.to("cpu").eval()), example, check_trace=False)
        return save_policy(traced, path, meta)
    finally:
        policy.to(device)
