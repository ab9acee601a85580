"""Writers of fixture files in each dataset's published layout (same file names, headers, column
order, units, quaternion order and time units), from synthetic motion with exact ground truth.

Each writer takes a :class:`Motion` (the truth, IMU frame, sensor -> world quaternions) and the
dataset-specific distortions the adapter must undo (frame misalignment, reference time base,
unit conventions), and writes the files under a dataset folder.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import scipy.io

from imubench.core import quat as Q
from imubench.datasets.synthetic import TrialSpec, generate_trial

G0 = 9.80665


@dataclass
class Motion:
    """Noise-free truth: t s, q sensor -> world (ENU), gyr rad/s, acc m/s² (specific force), mag µT."""

    t: np.ndarray
    q: np.ndarray
    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray

    @property
    def n(self):
        return len(self.t)

    def take(self, idx) -> Motion:
        return Motion(self.t[idx], self.q[idx], self.gyr[idx], self.acc[idx], self.mag[idx])


def motion(fs: float, duration: float, seed: int = 1, rate_deg: float = 60.0, acc_rms: float = 1.0) -> Motion:
    """Synthetic motion (5 s rest, then rotation about all axes) from imubench's generator."""
    spec = TrialSpec(f"fixture_{seed}", fs, duration, rate_deg, (0.1, 0.8), acc_rms, ("fixture",))
    tr = generate_trial(spec, seed, noise_free=True)
    return Motion(np.array(tr.t), np.array(tr.quat_ref), np.array(tr.gyr), np.array(tr.acc), np.array(tr.mag))


def rotation(axis, deg) -> np.ndarray:
    return Q.from_axis_angle(np.asarray(axis, float), np.radians(deg))


def in_body(m: Motion, b: np.ndarray) -> Motion:
    """The same motion seen by a sensor whose frame is rotated by ``b`` (that sensor -> IMU)."""
    bc = Q.conj(b)
    return Motion(m.t, Q.mul(m.q, b), Q.rotate(bc, m.gyr), Q.rotate(bc, m.acc), Q.rotate(bc, m.mag))


# -- RepoIMU -------------------------------------------------------------------------------------------
REPO_HEAD = ("Time (s);Vicon Orientation;;;;IMU Acceleration;;;IMU Gyroscope;;;IMU Magnetometer;;;\n"
             ";W;X;Y;Z;X;Y;Z;X;Y;Z;X;Y;Z;\n")


def repoimu_rows(t, q, acc, gyr, mag_au, fmt="%.7g") -> str:
    data = np.column_stack([t, q, acc, gyr, mag_au])
    return "".join(";".join(fmt % v for v in row) + "\n" for row in data)   # no trailing ';' on data lines


def write_repoimu_tstick(root: Path, name: str, m: Motion, b_marker: np.ndarray, start_frame: np.ndarray | None = None,
                         static: bool = False) -> Path:
    """``root/TStick/<name>.csv``: the Vicon quaternion of a marker body rotated by ``b_marker``
    (IMU -> marker), expressed relative to its first sample (``q[0]`` = identity), scalar first."""
    q_marker = Q.mul(m.q, Q.conj(b_marker))
    q_file = Q.mul(Q.conj(q_marker[0]), q_marker) if start_frame is None else Q.mul(start_frame, q_marker)
    q_file = q_file * np.where(q_file[:, :1] < 0, -1, 1)
    if static:
        q_file = np.zeros_like(q_file)
    path = root / "TStick" / f"{name}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(REPO_HEAD + repoimu_rows(m.t + 0.01, q_file, m.acc, m.gyr, m.mag / 50.0))
    return path


def write_repoimu_pendulum(root: Path, name: str, m: Motion, hold: int = 3) -> tuple[Path, int]:
    """``root/Pendulum/<name>.csv``: rows at the truth's rate with IMU values refreshed only every
    ``hold`` rows (the repeated-sample artefact). Returns the path and the number of unique IMU rows."""
    idx = (np.arange(m.n) // hold) * hold
    q_file = Q.mul(Q.conj(m.q[0]), m.q)
    path = root / "Pendulum" / f"{name}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(REPO_HEAD + repoimu_rows(m.t, q_file, m.acc[idx], m.gyr[idx], m.mag[idx] / 50.0))
    return path, len(np.unique(idx))


# -- BROAD ----------------------------------------------------------------------------------------------
def broad_arrays(m: Motion, fs: float) -> dict:
    q = m.q.copy()
    q[100:130] = np.nan                                  # marker occlusion
    movement = m.t >= 5.0
    return {"imu_gyr": m.gyr, "imu_acc": m.acc, "imu_mag": m.mag, "opt_quat": q, "opt_pos": np.zeros((m.n, 3)),
            "movement": movement, "sampling_rate": fs}


def write_broad(root: Path, stem: str, m: Motion, fs: float, fmt: str = "hdf5") -> Path:
    a = broad_arrays(m, fs)
    if fmt == "hdf5":
        path = root / "data_hdf5" / f"{stem}.hdf5"
        path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(path, "w") as f:
            for k, v in a.items():
                if k != "sampling_rate":
                    f[k] = v
            f.attrs["sampling_rate"] = fs
    elif fmt == "mat":
        path = root / "data_mat" / f"{stem}.mat"
        path.parent.mkdir(parents=True, exist_ok=True)
        a = dict(a, movement=a["movement"].astype(np.uint8)[:, None], sampling_rate=np.array([[fs]]))
        scipy.io.savemat(path, a)
    elif fmt == "mat73":  # MATLAB v7.3: HDF5 with a 512-byte MATLAB header, arrays column-major
        path = root / "data_mat" / f"{stem}.mat"
        path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(path, "w", userblock_size=512) as f:
            for k, v in a.items():
                arr = np.asarray(v, dtype=np.uint8 if k == "movement" else float)
                f[k] = np.atleast_2d(arr).T if arr.ndim == 2 else arr[None, :] if arr.ndim == 1 else arr.reshape(1, 1)
        header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
        with open(path, "r+b") as fh:
            fh.write(header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM")
    else:
        raise ValueError(fmt)
    trials = root / "trials.json"
    meta = json.loads(trials.read_text()) if trials.exists() else {"groups": [], "trials": {}}
    meta["trials"][stem] = {"description": "fixture", "groups": ["all_trials", "undisturbed", "rotation", "slow"]}
    trials.write_text(json.dumps(meta))
    return path


# -- Sassari -------------------------------------------------------------------------------------------
SASSARI_UNITS = ("AP1", "AP2", "SH1", "SH2", "XS1", "XS2")


def sassari_mounts() -> dict[str, np.ndarray]:
    """Unit -> board rotations (each unit sits differently on the board)."""
    axes = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (0, 1, 1), (1, 0, 1)]
    return {u: rotation(ax, 15.0 + 30 * i) for i, (u, ax) in enumerate(zip(SASSARI_UNITS, axes, strict=True))}


def write_sassari(root: Path, stem: str, board: Motion) -> tuple[Path, dict[str, Motion]]:
    """``root/<stem>.mat`` with AP1..XS2 (N x 14), Qs (N x 4) of the board, wVicon, phase indices."""
    out, units = {}, {}
    for u, b in sassari_mounts().items():
        mu = in_body(board, b)
        units[u] = mu
        vendor_q = Q.mul(Q.from_heading(0.3), mu.q)          # the vendor's own orientation (unused)
        out[u] = np.column_stack([np.arange(board.n) % 65536, mu.acc, mu.gyr, mu.mag / 45.0, vendor_q])
    qs = board.q.copy()
    qs[50:60] = np.nan
    out["Qs"] = qs
    out["wVicon"] = board.gyr
    n = board.n
    out.update(indz=np.array([[1, n // 4]]), indx=np.array([[n // 4, n // 2]]), indy=np.array([[n // 2, 3 * n // 4]]),
               indarb=np.array([[3 * n // 4, n]]))
    path = root / f"{stem}.mat"
    path.parent.mkdir(parents=True, exist_ok=True)
    scipy.io.savemat(path, out)
    for u in units:                                      # what the adapter should recover
        units[u].q[50:60] = np.nan
    return path, units


# -- OxIOD -----------------------------------------------------------------------------------------------
def write_oxiod(root: Path, category: str, folder: str, k: int, m: Motion, b_vicon: np.ndarray,
                glitches: dict[int, tuple[int, np.ndarray]] | None = None, lag: int = 0) -> tuple[Path, Path]:
    """``root/<category>/<folder>/syn/imu<k>.csv`` and ``vi<k>.csv`` (headerless), Core Motion
    conventions (G, gravity pointing down), Vicon object rotated by ``b_vicon`` (IMU -> object).

    ``glitches`` {first row: (rows, rotation)}: Vicon rows turned by ``rotation`` (world frame)
    where the motion does not turn, as in the published files; ``lag``: the Vicon rows are the
    pose ``lag`` samples later than the IMU row they share (a pairing offset)."""
    syn = root / category / folder / "syn"
    syn.mkdir(parents=True, exist_ok=True)
    down = Q.rotate(Q.conj(m.q), np.array([0.0, 0.0, -9.81])) / G0
    user = -m.acc / G0 - down
    eul = np.zeros((m.n, 3))
    time = np.full(m.n, 1.5e11)
    imu = np.column_stack([time, eul, m.gyr, down, user, m.mag])
    lines = []
    for row in imu:
        lines.append(f"{row[0]:.2E}," + ",".join(f"{v:.9g}" for v in row[1:]))
    (syn / f"imu{k}.csv").write_text("\n".join(lines) + "\n")
    q_true = np.concatenate([m.q[lag:], np.repeat(m.q[-1:], lag, axis=0)]) if lag else m.q
    q_obj = Q.mul(q_true, Q.conj(b_vicon))
    for start, (rows, rot) in (glitches or {}).items():
        q_obj[start:start + rows] = Q.mul(rot, q_obj[start:start + rows])
    pos = np.column_stack([np.sin(m.t), np.cos(m.t), np.full(m.n, 1.2)])
    vi = np.column_stack([time, 12978 + np.arange(m.n), pos, q_obj[:, 1:], q_obj[:, :1]])
    lines = [f"{r[0]:.2E},{int(r[1])}," + ",".join(f"{v:.9g}" for v in r[2:]) for r in vi]
    (syn / f"vi{k}.csv").write_text("\n".join(lines) + "\n")
    return syn / f"imu{k}.csv", syn / f"vi{k}.csv"


# -- RIDI ---------------------------------------------------------------------------------------------------
RIDI_COLUMNS = ("time,gyro_x,gyro_y,gyro_z,acce_x,acce_y,acce_z,linacce_x,linacce_y,linacce_z,grav_x,grav_y,grav_z,"
                "magnet_x,magnet_y,magnet_z,pos_x,pos_y,pos_z,ori_w,ori_x,ori_y,ori_z,rv_w,rv_x,rv_y,rv_z").split(",")


def write_ridi(root: Path, name: str, m: Motion, t0_ns: float = 3.0761134e12, magnet: bool = True) -> Path:
    """``root/data_publish_v2/<name>/processed/data.csv`` as gen_dataset.py writes it (pandas to_csv)."""
    grav = Q.rotate(Q.conj(m.q), np.array([0.0, 0.0, 9.81]))
    rv = Q.mul(Q.from_heading(1.0), m.q)
    mag = m.mag if magnet else np.zeros_like(m.mag)
    data = np.column_stack([t0_ns + np.round(m.t * 1e9), m.gyr, m.acc, m.acc - grav, grav, mag,
                            np.zeros((m.n, 3)), m.q, rv])
    path = root / "data_publish_v2" / name / "processed" / "data.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(data, columns=RIDI_COLUMNS).to_csv(path)
    return path


# -- RoNIN ------------------------------------------------------------------------------------------------
RONIN_CALIBRATION = {"imu_init_gyro_bias": [0.0123, -0.0071, 0.0042], "imu_acce_bias": [0.05, -0.11, 0.21],
                     "imu_acce_scale": [1.01, 0.985, 1.02]}


def write_ronin(root: Path, group: str, name: str, m: Motion, start_frame: int = 100, t0: float = 1234.5,
                ekf: bool = True, calibration: dict | None = None) -> Path:
    """``root/<group>/<name>/data.hdf5`` + ``info.json`` in the released layout (the authors'
    ``compile_dataset_h5.py``): raw streams the authors' loader calibrates (``gyro_uncalib`` with
    the initial gyro bias, ``acce`` with bias and scale), ``game_rv`` in its own z-up frame (another
    heading), ``tango_ori`` of the second device, whose first sample with ``start_calibration``
    (IMU -> Tango device) gives the IMU's pose in the Tango frame = the truth; ``ekf_ori`` only
    when ``ekf``."""
    cal = dict(RONIN_CALIBRATION, **(calibration or {}))
    d = root / group / name
    d.mkdir(parents=True, exist_ok=True)
    start_cal = rotation((0.2, 1, -0.3), 37.0)                           # IMU device -> Tango device
    tango = Q.mul(m.q, Q.conj(start_cal))
    tango[1:] = Q.mul(tango[1:], rotation((0, 1, 0), 5.0))              # the devices move apart after the start
    game_rv = Q.mul(Q.from_heading(0.7), m.q)
    gyro_uncalib = m.gyr + np.asarray(cal["imu_init_gyro_bias"])
    acce = m.acc / np.asarray(cal["imu_acce_scale"]) + np.asarray(cal["imu_acce_bias"])
    grav = Q.rotate(Q.conj(m.q), np.array([0.0, 0.0, 9.81]))
    with h5py.File(d / "data.hdf5", "w") as f:
        s = f.create_group("synced")
        s["time"] = t0 + m.t
        # Android's own (drifting) bias estimate
        s["gyro"] = gyro_uncalib - 0.9 * np.asarray(cal["imu_init_gyro_bias"])
        s["gyro_uncalib"] = gyro_uncalib
        s["acce"] = acce
        s["magnet"] = m.mag
        s["game_rv"] = game_rv
        s["rv"] = Q.mul(Q.from_heading(-0.2), m.q)
        s["grav"] = grav
        s["linacce"] = m.acc - grav
        p = f.create_group("pose")
        p["tango_pos"] = np.zeros((m.n, 3))
        p["tango_ori"] = tango
        if ekf:
            p["ekf_ori"] = Q.mul(Q.from_heading(-1.1), Q.mul(m.q, rotation((1, 0, 0), 1.0)))
    info = {"type": "annotated", "length": float(m.t[-1]), "date": "01/02/19", "device": "asus4",
            "imu_reference_time": 1.5e18, "tango_reference_time": 1.5e18, **cal,
            "imu_end_gyro_bias": [0.013, -0.007, 0.004], "gyro_integration_error": 12.3, "grv_ori_error": 4.5,
            "ekf_ori_error": 2.1 if ekf else 400.0, "start_calibration": [float(v) for v in start_cal],
            "end_calibration": [float(v) for v in start_cal], "imu_time_offset": -0.012,
            "align_tango_to_body": [1.0, 0.0, 0.0, 0.0], "start_frame": start_frame}
    (d / "info.json").write_text(json.dumps(info))
    return d / "data.hdf5"


# -- EuRoC / TUM-VI ----------------------------------------------------------------------------------------
IMU_HEADER = ("#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
              "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]")
EUROC_GT_HEADER = ("#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
                   "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], "
                   "b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], "
                   "b_a_RS_S_z [m s^-2]")
TUMVI_MOCAP_HEADER = "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []"
T0_NS = 1403636579758555392


def _ns(t):
    return T0_NS + np.round(t * 1e9).astype(np.int64)


def write_imu0(seq: Path, m: Motion) -> Path:
    path = seq / "mav0" / "imu0" / "data.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [f"{ns},{','.join(f'{v:.17g}' for v in np.r_[g, a])}"
            for ns, g, a in zip(_ns(m.t), m.gyr, m.acc, strict=True)]
    path.write_text(IMU_HEADER + "\n" + "\n".join(rows) + "\n")
    return path


def write_euroc_gt(seq: Path, m: Motion, b_w: np.ndarray | None = None, b_a: np.ndarray | None = None) -> Path:
    """``state_groundtruth_estimate0/data.csv``: pose of the IMU, zero velocity, and the biases
    ``b_w`` (rad/s), ``b_a`` (m/s²) per row (N, 3) that the ground truth estimates (default 0)."""
    path = seq / "mav0" / "state_groundtruth_estimate0" / "data.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    b_w = np.zeros((m.n, 3)) if b_w is None else np.broadcast_to(b_w, (m.n, 3))
    b_a = np.zeros((m.n, 3)) if b_a is None else np.broadcast_to(b_a, (m.n, 3))
    rows = [f"{ns}," + ",".join(f"{v:.17g}" for v in np.r_[np.zeros(3), q, np.zeros(3), bw, ba])
            for ns, q, bw, ba in zip(_ns(m.t), m.q, b_w, b_a, strict=True)]
    path.write_text(EUROC_GT_HEADER + "\n" + "\n".join(rows) + "\n")
    return path


def write_tumvi_mocap(seq: Path, m: Motion) -> Path:
    path = seq / "mav0" / "mocap0" / "data.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [f"{ns}," + ",".join(f"{v:.17g}" for v in np.r_[np.ones(3), q]) for ns, q in zip(_ns(m.t), m.q, strict=True)]
    path.write_text(TUMVI_MOCAP_HEADER + "\n" + "\n".join(rows) + "\n")
    return path
