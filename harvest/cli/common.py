"""What every ``harvest`` command shares: the root group (one ``error:`` line and exit 2 for a
HarvestError), the sub-command groups, :func:`emit` and the common options."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional

import typer
from typer.core import TyperGroup

from harvest import __version__
from harvest.engine.trust import TRUST_HELP
from harvest.errors import HarvestError

# OpenMP threads that spin while waiting stall 10-40x when the CPU is shared (a robot PC running
# other nodes, CI); torch is imported later, inside the commands, so this default takes effect.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


class _HarvestGroup(TyperGroup):
    """Root group: turns HarvestError and click usage errors into one ``error:`` line, exit 2."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        debug = os.environ.get("HARVEST_DEBUG") == "1"
        try:
            rv = super().main(args=args, prog_name=prog_name, complete_var=complete_var,
                              standalone_mode=False, **extra)
        except HarvestError as exc:
            if debug:
                raise
            typer.echo(f"error: {exc}", err=True)
            sys.exit(2)
        except typer.Abort:
            typer.echo("error: interrupted", err=True)
            sys.exit(130)
        except Exception as exc:
            # click's usage errors (typer vendors click; match by shape, not by private import)
            if debug or not (hasattr(exc, "format_message") and hasattr(exc, "exit_code")):
                raise
            if type(exc).__name__ == "NoArgsIsHelpError":  # bare `harvest` / `harvest train`: show help
                typer.echo(exc.format_message())
                sys.exit(0)
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else "harvest"
            typer.echo(f"error: {exc.format_message()} (see '{where} --help')", err=True)
            sys.exit(2)
        code = rv if isinstance(rv, int) else 0
        if standalone_mode:
            sys.exit(code)
        return code


_SETTINGS = {"help_option_names": ["-h", "--help"]}

app = typer.Typer(cls=_HarvestGroup, add_completion=False, no_args_is_help=True,
                  pretty_exceptions_enable=False, rich_markup_mode=None, context_settings=_SETTINGS,
                  help="Train, evaluate and run the HarvestFlex fault-diagnosis and self-recovery method.")


def _group(help_text: str) -> typer.Typer:
    return typer.Typer(no_args_is_help=True, pretty_exceptions_enable=False, rich_markup_mode=None,
                       context_settings=_SETTINGS, help=help_text)


data_app = _group("Synthetic data, dataset checks, Labelme / COCO / instance-mask import, COCO export, label views and stats.")
train_app = _group("Train SRR-Net, the grasp classifier or the slip classifier.")
eval_app = _group("Score models and prediction files against labelled data.")
predict_app = _group("Run a trained model on images or video.")
extract_app = _group("Derive datasets from model outputs.")
export_app = _group("Export models to TorchScript, torch.export, AOTInductor, ONNX or OpenVINO for a robot.")
info_app = _group("Parameter counts, GFLOPs and layer summaries.")
reproduce_app = _group("Reproduce the paper's tables (measured beside paper).")
for _name, _sub in [("data", data_app), ("train", train_app), ("eval", eval_app), ("predict", predict_app),
                    ("extract", extract_app), ("export", export_app), ("info", info_app),
                    ("reproduce", reproduce_app)]:
    app.add_typer(_sub, name=_name)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"harvest {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """harvest: HarvestFlex fault diagnosis and self-recovery toolkit."""


def emit(tables, out: Optional[Path]) -> None:
    """Print table(s) to the terminal and, with ``--out``, write them by extension."""
    from harvest.engine.tables import Table, write_tables

    items = [tables] if isinstance(tables, Table) else list(tables)
    for t in items:
        typer.echo(t.to_terminal())
        typer.echo("")
    if out is not None:
        written = write_tables(items, out)
        typer.echo(f"wrote {written}")


OutOption = typer.Option(None, "--out", help="Also write the table(s) to FILE (.json, .csv or .md).")
SetOption = typer.Option(None, "--set", help="Override a config key: --set a.b=value (repeatable).")
# inference precision (harvest/engine/precision.py): autocast for the forward pass, post-processing in fp32
HalfOption = typer.Option(False, "--half", help="Half precision: bf16 on the CPU (needs avx512_bf16/AMX, else "
                                                "fp32 with a warning), fp16 on a CUDA GPU.")
DtypeOption = typer.Option(None, "--dtype", help="Forward-pass precision: fp32 (default), bf16 (CPU or GPU) or "
                                                 "fp16 (GPU).")

GraspWeightsOption = typer.Option(None, "--grasp-weights", help="Grasp model (best.pt or an ONNX export; "
                                  "TorchScript/.pt2 only with --trust-code): decide on synthetic deflating "
                                  "frames instead of the configured confusion.")
SlipWeightsOption = typer.Option(None, "--slip-weights", help="Slip LSTM (best.pt or an ONNX export; "
                                 "TorchScript/.pt2 only with --trust-code): decide on synthetic snap-off "
                                 "episodes instead of the configured confusion.")
TrustCodeOption = typer.Option(False, "--trust-code", help=TRUST_HELP)
SnapWeightsOption = typer.Option(None, "--snap-weights", help="SnapData SRR-Net: extract the slip features from "
                                 "the rendered frames (default: the episodes' ground-truth features).")


def check_table_out(out: Optional[Path]) -> None:
    """An ``--out`` table file, checked before any long work (its extension picks the format)."""
    if out is not None:
        from harvest.engine.tables import check_out_path

        check_out_path(out)


def resume_folder(resume: bool, out: Optional[Path]) -> Optional[Path]:
    """``--resume`` (a flag) with ``--out RUN_DIR`` → the run folder to continue, or None: the
    trainers take that folder (``harvest.engine.run.resume_checkpoint``)."""
    if not resume:
        return None
    if out is None:
        raise HarvestError("--resume needs the run folder: pass --out RUN_DIR (the folder holding weights/last.pt)")
    return out
