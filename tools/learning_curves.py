"""Draw docs/img/learning_curves_window.png, learning_curves_window_derotated.png and
learning_curves_gru.png from the training logs in docs/train-logs/ (each a run's log.csv) and the
shipped checkpoints (one point each, their best epoch): `python tools/learning_curves.py` from the
repository root."""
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
    "Model C, 1 s windows, 24 epochs": "modelc-rate100-e24.csv",
    "Model C, 4 s windows (input 25 Hz, stopped)": "modelc-rate25.csv",
    "Model C, native rate (0.35 s at 286 Hz)": "modelc-long.csv",
    "Model C, 2 s, --synthetic 30 (stopped)": "modelc-rate50-syn30.csv",
    "Model C, 2 s, --augment-rotation 180 (stopped)": "modelc-rate50-rot180.csv",
    "Model C, 2 s, --augment-rotation 30": "modelc-rate50-rot30.csv",
    "Model C, 2 s, --augment-rotation 30, 40 epochs": "modelc-rate50-rot30-e40.csv",
    "Model A, 2 s, --augment-rotation 30": "modela-rate50-rot30.csv",
}
#: the derotated-accelerometer runs (--net derotate=1), with the raw-input files they replaced
DEROTATED_RUNS = {
    "Model A, 2 s, derotated, --augment-rotation 30 (shipped)": "modela-derot-rate50-rot30.csv",
    "Model B, 2 s, derotated, --augment-rotation 30, lstm 16 (shipped before)": "modelb-derot-rate50-rot30.csv",
    "Model C, 2 s, derotated, --augment-rotation 30 (shipped)": "modelc-derot-rate50-rot30.csv",
    "Model A, 4 s, derotated (stopped)": "modela-derot-rate25.csv",
    "Model B, 4 s, derotated (stopped)": "modelb-derot-rate25.csv",
    "Model C, 4 s, derotated (stopped)": "modelc-derot-rate25.csv",
    "Model B, 4 s, derotated, --augment-rotation 30 (stopped)": "modelb-derot-rate25-rot30.csv",
    "Model B, 2 s, derotated, --augment-rotation 30, lstm 32 (shipped)": "modelb-derot-lstm32-rot30.csv",
    "Model A, 2 s, raw input (shipped before)": "modela-rate50.csv",
    "Model B, 2 s, raw input (shipped before)": "modelb-rate50.csv",
    "Model C, 1 s, raw input (shipped before)": "modelc-rate100-e24.csv",
}
GRU_RUNS = {"GRU, raw input, 200-epoch cosine plan": "gru-e200.csv",
            "GRU, raw input, the same with --augment-rotation 30 (shipped before)": "gru-rot30.csv",
            "GRU, raw input, --augment-rotation 180 (stopped)": "gru-rot180.csv",
            "GRU, derotated averages, 60 epochs": "gru-derot-e60.csv",
            "GRU, derotated averages, 200 epochs (stopped)": "gru-derot.csv",
            "GRU, derotated averages, skip=1, 100 epochs (stopped)": "gru-derot-skip-e100.csv",
            "GRU, derotated averages, blend=1, 60 epochs": "gru-derot-blend-e60.csv",
            "GRU, derotated averages, blend=1, dropout 0.2, 60 epochs": "gru-derot-blend-drop-e60.csv",
            "GRU, derotated averages, blend=1, 120 epochs (shipped until this session)": "gru-derot-blend-e120.csv",
            "GRU, Butterworth low-passes (avg_order=2), blend=1, 60 epochs (shipped)": "gru-derot-blend-bw2-e60.csv"}


def _existing(runs: dict[str, str]) -> dict[str, Path]:
    return {label: LOGS / name for label, name in runs.items() if (LOGS / name).is_file()}


def main() -> None:
    window = _existing(WINDOW_RUNS)
    plot_learning_curves(window, IMG / "learning_curves_window.png",
                         title="Models A/B/C: validation error against training windows seen",
                         xlabel="training windows seen")
    print("wrote", IMG / "learning_curves_window.png", "from", ", ".join(p.name for p in window.values()))
    derot = _existing(DEROTATED_RUNS)
    plot_learning_curves(derot, IMG / "learning_curves_window_derotated.png",
                         title="Models A/B/C with the derotated accelerometer: validation error against windows seen",
                         xlabel="training windows seen")
    print("wrote", IMG / "learning_curves_window_derotated.png", "from", ", ".join(p.name for p in derot.values()))
    gru = _existing(GRU_RUNS)
    plot_learning_curves(gru, IMG / "learning_curves_gru.png", points={"shipped gru.pt": shipped_weights("gru")},
                         title="RIANN-style GRU: validation error against training samples seen",
                         xlabel="training samples seen", log_y=True)  # 0.7 to 20 deg
    print("wrote", IMG / "learning_curves_gru.png", "from", ", ".join(p.name for p in gru.values()))


if __name__ == "__main__":
    main()
