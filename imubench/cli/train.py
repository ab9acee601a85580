"""`imubench train`: train a learned estimator (thin layer over :func:`imubench.training.train`)."""
from __future__ import annotations

import shlex

import click

from ..core.errors import UsageError
from .common import CATALOG, DATASET_OPTION, command_line, console, csv_list, err_console, user_errors


def _net_options(values) -> dict:
    """``--net lstm=16 --net dense=64`` -> ``{"lstm": 16, "dense": 64}`` (ints, floats or strings)."""
    out = {}
    for item in values:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise click.BadParameter(f"expected KEY=VALUE, got {item!r}", param_hint="--net")
        for conv in (int, float):
            try:
                out[key.strip()] = conv(raw)
                break
            except ValueError:
                continue
        else:
            out[key.strip()] = raw
    return out


@click.command("train")
@click.option("--model", "-m", default=None,
              help="modela, modelb, modelc, gru, grucf or a model a --plugin declares (case-insensitive); required "
                   "unless --reproduce.")
@click.option("--datasets", "-d", default=None, callback=csv_list,
              help="Comma-separated dataset specs, e.g. broad:train,repoimu:train; required unless --reproduce.")
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="Output folder: best.pt, last.pt, log.csv, curve.png.")
@CATALOG
@click.option("--data-root", type=click.Path(file_okay=False), default=None, help="Folder holding the real datasets.")
@click.option("--trials", "-t", default=None, help="Glob on trial names (comma-separated alternatives).")
@DATASET_OPTION
@click.option("--exclude", callback=csv_list, default=None,
              help="Globs on trial keys (dataset/name, comma-separated) to leave out.")
@click.option("--epochs", type=int, default=50, show_default=True, help="Passes over the training data.")
@click.option("--loss", default="qme", show_default=True,
              help="qip, qipa, qme, qmea, qmeant, incl, qsgd, qsgd2, qipmse.")
@click.option("--batch-size", type=int, default=None,
              help="Windows (A/B/C; default 500) or sequences (GRU; default 32) per batch.")
@click.option("--lr", type=float, default=0.00156, show_default=True, help="Adam learning rate.")
@click.option("--lr-schedule", type=click.Choice(["constant", "cosine"]), default="constant", show_default=True,
              help="Learning rate over the epochs: constant, or cosine decay to 1 % of --lr.")
@click.option("--weight-decay", type=float, default=0.0, show_default=True, help="Adam's L2 weight decay.")
@click.option("--grad-clip", type=float, default=None,
              help="Max gradient norm (default: off for A/B/C, 1.0 for the GRU).")
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda, cuda:1 or auto.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the initial weights and of every epoch's batches.")
@click.option("--threads", type=int, default=1, show_default=True, help="torch CPU threads.")
@click.option("--val-fraction", type=float, default=0.2, show_default=True,
              help="Share of each dataset's trials held out for validation.")
@click.option("--val-trials", callback=csv_list, default=None,
              help="Explicit validation trials (dataset/name, comma-separated).")
@click.option("--stride", type=int, default=2, show_default=True,
              help="Samples between training-window targets (A/B/C).")
@click.option("--windows-per-epoch", type=int, default=0, show_default=True,
              help="Random windows drawn per epoch (0: all at --stride).")
@click.option("--val-stride", type=int, default=10, show_default=True,
              help="Inference stride on validation trials (A/B/C).")
@click.option("--seq-len", type=int, default=400, show_default=True, help="GRU: samples per training sequence.")
@click.option("--tbptt", type=int, default=0, show_default=True,
              help="GRU: truncate backpropagation every N samples (0: off).")
@click.option("--warmup", type=int, default=0, show_default=True,
              help="GRU: samples at the start of each sequence left out of the loss.")
@click.option("--init-from-reference", is_flag=True,
              help="grucf: start each training sequence at its reference attitude.")
@click.option("--burn-in", is_flag=True, help="grucf: start each training sequence from the state the current weights "
                                               "reach over the trial before it (no gradient; once per epoch).")
@click.option("--sequences-per-epoch", type=int, default=0, show_default=True,
              help="GRU: sequences per epoch (0: samples/seq-len).")
@click.option("--synthetic", type=int, default=0, show_default=True,
              help="Add this many randomised synthetic training trials.")
@click.option("--augment-rotation", type=float, default=0.0, show_default=True, metavar="DEG",
              help="Show each training window (A/B/C) or sequence (GRU) as a virtual sensor turned by a random "
                   "rotation (axis uniform, angle uniform in [0, DEG]) would record it; 0: off.")
@click.option("--net", "net", multiple=True, metavar="KEY=VALUE", help="Network width, repeatable: --net lstm=16.")
@click.option("--malloc-tuning/--no-malloc-tuning", default=True, show_default=True,
              help="Keep freed memory in the process (glibc mallopt): fewer page faults, same numbers.")
@click.option("--resume", is_flag=True, help="Continue from OUT/last.pt (same settings required).")
@click.option("--lr-find", is_flag=True, help="Run the learning-rate range test (writes lr_find.png/.csv) and exit.")
@click.option("--export", "export_to", type=click.Path(dir_okay=False), default=None,
              help="Copy the best checkpoint here when done.")
@click.option("--reproduce", "reproduce_from", default=None, metavar="CHECKPOINT",
              help="Re-run the training recorded in CHECKPOINT (a file, or modela/modelb/modelc/gru/grucf for the "
                   "shipped weights) into OUT and compare; only --out, --data-root and --device apply. Exit 1 if the "
                   "validation error differs by more than --tolerance.")
@click.option("--tolerance", type=float, default=0.05, show_default=True,
              help="--reproduce: allowed relative difference of the validation error.")
@click.option("--plugin", "plugins", multiple=True, metavar="FILE.py|MODULE",
              help="Python file or module imported first; it may declare a learned model "
                   "(imubench.estimators.learned.declarations). Repeatable; recorded for --resume and --reproduce.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
@click.pass_context
@user_errors
def train_cmd(ctx, model, datasets, out, data_root, trials, dataset_options, exclude, epochs, loss, batch_size, lr,
              lr_schedule, weight_decay, grad_clip, device, seed, threads, val_fraction, val_trials, stride,
              windows_per_epoch,
              val_stride, seq_len, tbptt, warmup, init_from_reference, burn_in, sequences_per_epoch, synthetic,
              augment_rotation, net, malloc_tuning, resume, lr_find, export_to, reproduce_from, tolerance, plugins,
              quiet) -> None:
    """Train Model A, B, C, the GRU or grucf on dataset trials; the best validation epoch is OUT/best.pt.

    Example: imubench train --model modelb --datasets broad:train,repoimu:train --epochs 50
    --loss qme --batch-size 500 --lr 0.00156 --device cpu --out weights/modelB

    Check a shipped checkpoint: imubench train --reproduce modela --out results/reproduce/modela
    """
    from ..estimators.learned.checkpoint import CheckpointError
    from ..training.outputs import export
    from ..training.trainer import TrainConfig, train

    if reproduce_from:
        _reproduce(reproduce_from, out, data_root, device if device != "cpu" else None, tolerance)
        return
    if not model or not datasets:
        raise click.UsageError("--model and --datasets are required (or use --reproduce CHECKPOINT)")

    try:  # TrainConfig checks the options: what it rejects is a usage error
        cfg = TrainConfig(model=model, datasets=datasets, out=out, data_root=data_root, trials=trials, exclude=exclude,
                          dataset_options=dataset_options,
                          epochs=epochs, loss=loss,
                          batch_size=batch_size, lr=lr, lr_schedule=lr_schedule, weight_decay=weight_decay,
                          grad_clip=grad_clip, device=device, seed=seed, threads=threads, val_fraction=val_fraction,
                          val_trials=val_trials, stride=stride, windows_per_epoch=windows_per_epoch,
                          val_stride=val_stride,
                          seq_len=seq_len, tbptt=tbptt, warmup=warmup, init_from_reference=init_from_reference,
                          burn_in=burn_in,
                          sequences_per_epoch=sequences_per_epoch, synthetic=synthetic,
                          augment_rotation=augment_rotation, net=_net_options(net),
                          resume=resume, progress=not quiet, lr_find=lr_find, malloc_tuning=malloc_tuning,
                          plugins=list(plugins), command=shlex.join(command_line(ctx)))
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    try:
        result = train(cfg, log=lambda s: err_console.print(s, highlight=False, soft_wrap=True))
    except CheckpointError as exc:
        raise UsageError(str(exc)) from exc
    if lr_find:
        res = result["lr_find"]
        console.print(f"suggested learning rate: {res['suggestion']:.3g} (steepest descent, the paper's rule), "
                      f"{res['min_over_10']:.3g} (a tenth of the loss minimum); plot: {out}/lr_find.png")
        return
    console.print(f"best validation inclination RMSE {result['val_incl_deg']:.3f}° at epoch {result['best_epoch']}; "
                  f"checkpoint {result['best']} ({result['training_seconds']:.0f} s of training)")
    if export_to:
        console.print(f"exported to {export(result['best'], export_to)}")


def _reproduce(source: str, out: str, data_root: str | None, device: str | None, tolerance: float) -> None:
    from ..estimators.learned.declarations import learned_model_names
    from ..estimators.learned.models import shipped_weights
    from ..training.reproduce import reproduce

    name = source.strip().lower()
    path = shipped_weights(name) if name in learned_model_names() and shipped_weights(name).is_file() else source
    err_console.print(f"re-running the training recorded in {path} into {out}", highlight=False)
    r = reproduce(path, out, data_root=data_root, device=device,
                  log=lambda s: err_console.print(s, highlight=False, soft_wrap=True))
    rel = abs(r["difference_deg"]) / max(abs(r["original_val_deg"]), 1e-12)
    console.print(f"{r['model']}: validation error recorded {r['original_val_deg']:.4f}° (epoch "
                  f"{r['original_best_epoch']}), reproduced {r['reproduced_val_deg']:.4f}° (epoch "
                  f"{r['reproduced_best_epoch']}), difference {r['difference_deg']:+.4f}° ({100 * rel:.2f} %); "
                  f"weights {'bit-identical' if r['identical_weights'] else 'differ'}; trial lists "
                  f"{'the same' if r['same_trials'] else 'DIFFER'}; {r['training_seconds']:.0f} s of training")
    if rel > tolerance or not r["same_trials"]:
        raise SystemExit(1)


def register(main: click.Group) -> None:
    main.add_command(train_cmd)
