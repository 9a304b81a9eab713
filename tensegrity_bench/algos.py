"""Algorithm names: the reference baselines' canonical spellings and the aliases users write.

The leaderboard ranks by algorithm, so ``G-SAC-2``, ``gsac2`` and ``g_sac_2`` must be one name.
:func:`canonical` maps a policy file's ``algo`` to the registry's spelling where it is one of the
reference algorithms (or an alias of one) and otherwise to a normalised form of itself (lower case,
dashes), so a user's algorithm keeps its own name. A user package may register its algorithm with
tags (``ALGOS.add("my-algo", "My algorithm", aliases=("myalgo",))``).
"""

from __future__ import annotations

import re

from tensegrity_bench.registry import Registry

ALGOS: Registry[str] = Registry("algorithm")  # canonical name -> the name in the paper
for _layers in (1, 2, 3):
    ALGOS.add(f"g-sac-{_layers}", f"G-SAC-{_layers}", reference=True, obs_mode="graph")
ALGOS.add("m-sac", "M-SAC", reference=True, obs_mode="flat", aliases=("sac-mlp", "mlp-sac"))
ALGOS.add("td3", "TD3", reference=True, obs_mode="flat")
ALGOS.add("ppo", "PPO", reference=True, obs_mode="flat")


def _normalised(name: str) -> str:
    return re.sub(r"[\s_]+", "-", name.strip().lower())


def canonical(name: str) -> str:
    """The registry's spelling of ``name`` (``GSAC2`` -> ``g-sac-2``), else ``name`` normalised.

    A name matches a registered algorithm or one of its ``aliases`` when they agree with case,
    spaces, underscores and dashes ignored.
    """
    text = _normalised(name)
    bare = text.replace("-", "")
    for algo in ALGOS:
        if bare in {n.replace("-", "") for n in (algo, *ALGOS.tags(algo).get("aliases", ()))}:
            return algo
    return text
