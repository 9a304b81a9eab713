"""``tbench export``: a TorchScript policy file as an ONNX policy file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tensegrity_bench.cli.errors import UserError, check_new_file, check_writable_dir


def export_cmd(
    policy: Annotated[Path, typer.Argument(help="A TorchScript policy file (policy.pt).")],
    onnx: Annotated[Path, typer.Option("--onnx", help="The ONNX policy file to write.")],
    overwrite: Annotated[bool, typer.Option(help="Replace an existing file.")] = False,
) -> None:
    """Write POLICY as an ONNX policy file (same metadata; inputs named after the observation, output `action`).

    The export is checked against the TorchScript file on sample observations (graph policies on two
    bar counts) before it is written; `tbench eval` scores either file.
    """
    from tensegrity_bench.onnx_policy import OnnxPolicyError, from_policy_file
    from tensegrity_bench.policy import Policy, PolicyError

    if onnx.suffix != ".onnx":
        raise UserError(f"--onnx must name a .onnx file, got {onnx}")
    check_new_file(onnx, overwrite, "policy files", "--onnx")
    check_writable_dir(onnx.parent, "--onnx")
    try:
        loaded = Policy(policy)
        if loaded.module is None:
            raise UserError(f"{policy} is an ONNX file already")
        from_policy_file(loaded, onnx)
    except (PolicyError, OnnxPolicyError) as err:
        raise UserError(str(err)) from None
    typer.echo(f"wrote {onnx}")
