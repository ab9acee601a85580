"""EuRoC MAV (Burri et al. 2016) and TUM-VI (Schubert et al. 2018), both in the ASL/EuRoC folder
format: ``<sequence>/mav0/imu0/data.csv`` and a ground-truth table, with nanosecond timestamps.

``imu0/data.csv``::

    #timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],
    a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]          (one line in the file)

Ground truth: EuRoC ``state_groundtruth_estimate0/data.csv`` (``#timestamp, p_RS_R_x [m], …,
q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v_RS_R_…, b_w_RS_S_…, b_a_RS_S_…``), the IMU body's
state estimated from Vicon (room sequences ``V1_*``, ``V2_*``) and the IMU; TUM-VI
``mocap0/data.csv`` (``#timestamp [ns], p_RS_R_x [m], …, q_RS_w [], q_RS_x [], q_RS_y [],
q_RS_z []``), the motion-capture pose of the IMU at 120 Hz (full coverage only in ``room1–6``).
``q_RS`` is Hamilton, scalar first, S (IMU) -> R (world): imubench's convention as is.

Alignment: both tables are given for the IMU frame on the IMU clock but at their own timestamps;
the reference is resampled onto the IMU timestamps by slerp, NaN outside its time span and
across gaps longer than 3 reference periods. The world frames are gravity-aligned with an
arbitrary heading. Rate/gravity agreement is recorded in ``meta``. TUM-VI: the dataset authors'
calibration (basalt's ``tumvi_512_ds_calib.json``) has ``T_imu_marker`` = identity and
``mocap_time_offset_ns`` = 0, i.e. ``mocap0`` is already the IMU's pose on the IMU clock, which
is how it is read (no rotation, no time shift).

EuRoC's ground truth also estimates the IMU biases ``b_w_RS_S`` (rad/s) and ``b_a_RS_S`` (m/s²;
``ω_true = ω_measured − b_w``): they are recorded in ``meta["reference"]["imu_bias"]``, the
rate/gravity diagnostic ``consistency`` uses the debiased signals (``consistency_raw``: as
measured), and option ``subtract_bias`` feeds the estimators the debiased signals (biases
linearly interpolated onto the IMU timestamps, held constant outside the ground truth's span).
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..core.trial import Trial
from .align import consistency, slerp_resample
from .base import register_dataset
from .catalog_adapter import CatalogAdapter
from .cleanup import check_finite, check_time, drop_duplicate_rows, reference_quaternions
from .readers import read_csv_numeric, require_file

IMU_COLUMNS = ("timestamp", "w_RS_S_x", "w_RS_S_y", "w_RS_S_z", "a_RS_S_x", "a_RS_S_y", "a_RS_S_z")
GT_COLUMNS = ("timestamp", "q_RS_w", "q_RS_x", "q_RS_y", "q_RS_z")
BIAS_COLUMNS = ("b_w_RS_S_x", "b_w_RS_S_y", "b_w_RS_S_z", "b_a_RS_S_x", "b_a_RS_S_y", "b_a_RS_S_z")
EUROC_SEQUENCES = ("V1_01_easy", "V1_02_medium", "V1_03_difficult", "V2_01_easy", "V2_02_medium", "V2_03_difficult")
GAP_PERIODS = 3.0


def read_imu0(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, dict]:
    """``(t s from the first sample, gyr rad/s, acc m/s², t0 ns, clean-up record)`` of an imu0 table."""
    c = read_csv_numeric(path, IMU_COLUMNS, header=True, integer=("timestamp",))
    ns = c["timestamp"]
    gyr = np.stack([c["w_RS_S_x"], c["w_RS_S_y"], c["w_RS_S_z"]], axis=1)
    acc = np.stack([c["a_RS_S_x"], c["a_RS_S_y"], c["a_RS_S_z"]], axis=1)
    t = (ns - ns[0]).astype(np.float64) * 1e-9
    t, cols, n_dup = drop_duplicate_rows(t, {"gyr": gyr, "acc": acc})
    check_time(path, "timestamp", t, row_offset=2)
    check_finite(path, "w_RS_S", cols["gyr"], row_offset=2)
    check_finite(path, "a_RS_S", cols["acc"], row_offset=2)
    return t, cols["gyr"], cols["acc"], int(ns[0]), {"imu_exact_duplicate_rows_dropped": n_dup, **c.notes}


def read_pose_table(path: Path, t0_ns: int, bias: bool = False
                    ) -> tuple[np.ndarray, np.ndarray, dict, np.ndarray | None]:
    """``(t s on the IMU's time axis, q_RS (M, 4), record, biases)`` of a ground-truth/mocap table.

    ``bias``: also read EuRoC's ``b_w_RS_S`` (rad/s) and ``b_a_RS_S`` (m/s²) as an (M, 6) array
    (gyro x, y, z, then accelerometer x, y, z); else ``None``.
    """
    c = read_csv_numeric(path, GT_COLUMNS + (BIAS_COLUMNS if bias else ()), header=True, integer=("timestamp",))
    t = (c["timestamp"] - t0_ns).astype(np.float64) * 1e-9
    q = np.stack([c["q_RS_w"], c["q_RS_x"], c["q_RS_y"], c["q_RS_z"]], axis=1)
    columns = {"q": q}
    if bias:
        columns["bias"] = np.stack([c[k] for k in BIAS_COLUMNS], axis=1)
    t, cols, n_dup = drop_duplicate_rows(t, columns)
    check_time(path, "timestamp", t, row_offset=2)
    if bias:
        check_finite(path, "b_w_RS_S/b_a_RS_S", cols["bias"], row_offset=2)
    q, rec = reference_quaternions(path, "q_RS", cols["q"], zero_is_missing=True, row_offset=2)
    rec["exact_duplicate_rows_dropped"] = n_dup
    rec.update(c.notes)
    return t, q, rec, cols.get("bias")


def bias_record(b: np.ndarray) -> dict:
    """Summary of EuRoC's estimated biases (M, 6) for ``meta``: mean and min/max per axis."""
    r = lambda v: [round(float(x), 6) for x in v]  # noqa: E731
    return {"source": "state_groundtruth_estimate0 b_w_RS_S, b_a_RS_S (the authors' batch estimate)",
            "b_w_RS_S_mean_rad_s": r(b[:, :3].mean(axis=0)), "b_w_RS_S_min_rad_s": r(b[:, :3].min(axis=0)),
            "b_w_RS_S_max_rad_s": r(b[:, :3].max(axis=0)), "b_a_RS_S_mean_m_s2": r(b[:, 3:].mean(axis=0)),
            "b_a_RS_S_min_m_s2": r(b[:, 3:].min(axis=0)), "b_a_RS_S_max_m_s2": r(b[:, 3:].max(axis=0))}


class _ASLAdapter(CatalogAdapter):
    gt_table = ""
    reference_source = ""
    has_bias = False

    def _sequences(self) -> dict[str, Path]:
        raise NotImplementedError

    def _index(self) -> dict[str, dict]:
        out = {}
        for name, seq in self._sequences().items():
            imu = seq / "mav0" / "imu0" / "data.csv"
            gt = seq / "mav0" / self.gt_table / "data.csv"
            if imu.is_file():
                out[name] = {"imu": imu, "gt": gt, "folder": seq.name}
        return out

    def trial_files(self, name: str) -> list[Path]:
        e = self._lookup(name)
        return [e["imu"], e["gt"]]

    def load_trial(self, name: str) -> Trial:
        e = self._lookup(name)
        t, gyr, acc, t0, cleanup = read_imu0(e["imu"])
        t_gt, q_gt, rec, b_gt = read_pose_table(require_file(e["gt"], f"{self.name} ground truth"), t0,
                                                bias=self.has_bias)
        period = float(np.median(np.diff(t_gt)))
        q = slerp_resample(t_gt, q_gt, t, max_gap=GAP_PERIODS * period)
        n = len(t)
        fs = (n - 1) / float(t[-1])
        valid = np.all(np.isfinite(q), axis=1)
        ref = {"source": self.reference_source, **rec, "rate_hz": round(1.0 / period, 2),
               "resampled": f"slerp onto imu0 timestamps, NaN across gaps > {GAP_PERIODS:g} periods",
               "coverage": round(float(valid.mean()), 4)}
        extra = {}
        if b_gt is not None:
            b = np.stack([np.interp(t, t_gt, b_gt[:, k]) for k in range(6)], axis=1)
            gyr_d, acc_d = gyr - b[:, :3], acc - b[:, 3:]
            ref.update(imu_bias=bias_record(b_gt), consistency_raw=consistency(t, gyr, acc, q),
                       consistency=consistency(t, gyr_d, acc_d, q))
            extra["bias_subtracted"] = bool(self.options["subtract_bias"])
            if self.options["subtract_bias"]:
                gyr, acc = gyr_d, acc_d
        else:
            ref["consistency"] = consistency(t, gyr, acc, q)
        meta = {**self.base_meta(name, [e["imu"], e["gt"]]), "reference": ref, "t0_ns": t0, "folder": e["folder"],
                "cleanup": cleanup, **extra}
        return Trial(dataset=self.name, name=name, t=t, fs=fs, gyr=gyr, acc=acc, mag=None, quat_ref=q,
                     ref_frame="z-up, arbitrary heading", heading_valid=False, eval_mask=valid,
                     tags=self.tags_for(name), source=str(e["imu"]), meta=meta)

    def tags_for(self, name: str) -> tuple[str, ...]:
        return ()


@register_dataset("euroc")
class EuRoCDataset(_ASLAdapter):
    """EuRoC MAV Vicon-room sequences (V1_01 … V2_03), 200 Hz ADIS16448, no magnetometer."""

    description = "EuRoC MAV (Burri et al. 2016): Vicon room sequences, 200 Hz, no magnetometer"
    default_options = {"subtract_bias": False}
    has_bias = True
    gt_table = "state_groundtruth_estimate0"
    reference_source = "state_groundtruth_estimate0 q_RS (IMU body -> world, from Vicon + IMU batch estimate)"

    def _sequences(self) -> dict[str, Path]:
        return {p.name: p for p in sorted(self.path.iterdir()) if p.is_dir() and p.name in EUROC_SEQUENCES}

    def tags_for(self, name):
        m = re.match(r"(V\d)_\d+_(\w+)", name)
        return (m.group(1).lower().replace("v", "room"), m.group(2)) if m else ()


@register_dataset("tumvi")
class TUMVIDataset(_ASLAdapter):
    """TUM-VI room1–6 (full motion-capture coverage), 200 Hz BMI160, no magnetometer."""

    description = "TUM-VI (Schubert et al. 2018): room1-6, 200 Hz, mocap reference"
    gt_table = "mocap0"
    reference_source = ("mocap0 q_RS (IMU -> mocap world, 120 Hz; the authors' calibration: T_imu_marker = "
                        "identity, mocap time offset 0)")

    def _sequences(self) -> dict[str, Path]:
        out: dict[str, Path] = {}
        # dataset-room1_512_16 (or _1024_16: the same IMU and mocap data); prefer 512
        for p in sorted(self.path.glob("dataset-room[1-6]_*"), key=lambda p: ("_512_" not in p.name, p.name)):
            m = re.match(r"dataset-(room[1-6])_\d+_16$", p.name)
            if m and p.is_dir() and m.group(1) not in out:
                out[m.group(1)] = p
        return out
