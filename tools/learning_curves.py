"""Draw docs/img/learning_curves_window.png and learning_curves_gru.png from the training logs in
docs/train-logs/ (each a run's log.csv) and the shipped checkpoints (one point each, their best
epoch): `python tools/learning_curves.py` from the repository root."""
from __future__ import annotations

from pathlib import Path

from imubench.estimators.learned.models import shipped_weights
from imubench.training.curves import plot_learning_curves

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "docs" / "train-logs"
IMG = ROOT / "docs" / "img"

#: label -> log file in docs/train-logs, in legend order
WINDOW_RUNS = {
    "Model A, 2 s windows (input 50 Hz)": "modela-rate50.csv",
    "Model B, 2 s windows (input 50 Hz)": "modelb-rate50.csv",
    "Model C, 2 s windows (input 50 Hz)": "modelc-rate50.csv",
    "Model C, 1 s windows (input 100 Hz), 80-epoch plan (stopped)": "modelc-rate100.csv",
    "Model C, 1 s windows, 24 epochs (shipped)": "modelc-rate100-e24.csv",
    "Model C, 4 s windows (input 25 Hz, stopped)": "modelc-rate25.csv",
    "Model C, native rate (0.35 s at 286 Hz)": "modelc-long.csv",
    "Model C, 2 s, --synthetic 30 (stopped)": "modelc-rate50-syn30.csv",
    "Model C, 2 s, --augment-rotation 180 (stopped)": "modelc-rate50-rot180.csv",
    "Model C, 2 s, --augment-rotation 30": "modelc-rate50-rot30.csv",
    "Model C, 2 s, --augment-rotation 30, 40 epochs": "modelc-rate50-rot30-e40.csv",
    "Model A, 2 s, --augment-rotation 30": "modela-rate50-rot30.csv",
}
GRU_RUNS = {"GRU, 200-epoch cosine plan": "gru-e200.csv",
            "GRU, the same with --augment-rotation 30 (shipped)": "gru-rot30.csv",
            "GRU, --augment-rotation 180 (stopped)": "gru-rot180.csv"}


def _existing(runs: dict[str, str]) -> dict[str, Path]:
    return {label: LOGS / name for label, name in runs.items() if (LOGS / name).is_file()}


def main() -> None:
    window = _existing(WINDOW_RUNS)
    plot_learning_curves(window, IMG / "learning_curves_window.png",
                         title="Models A/B/C: validation error against training windows seen",
                         xlabel="training windows seen")
    print("wrote", IMG / "learning_curves_window.png", "from", ", ".join(p.name for p in window.values()))
    gru = _existing(GRU_RUNS)
    plot_learning_curves(gru, IMG / "learning_curves_gru.png", points={"shipped gru.pt": shipped_weights("gru")},
                         title="RIANN-style GRU: validation error against training samples seen",
                         xlabel="training samples seen")
    print("wrote", IMG / "learning_curves_gru.png", "from", ", ".join(p.name for p in gru.values()))


if __name__ == "__main__":
    main()
