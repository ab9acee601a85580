"""Property-based tests (hypothesis) of the CSV adapters: random valid files round-trip exactly;
randomly corrupted files either raise an error naming the file, or load with a recorded clean-up
to exactly the data that was intact — never another exception, never silently different data."""
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import published_layouts as layouts
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imubench.core import quat as Q
from imubench.core.trial import TrialValidationError
from imubench.datasets import DatasetFormatError, get_dataset

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
CORRUPTIONS = ("truncate", "garbage", "delete_cell", "blank_cell", "dup_row", "swap_rows", "drop_header")


def random_imu(seed: int, n: int):
    rng = np.random.default_rng(seed)
    t = np.round(0.5 + 0.01 * np.arange(n) + rng.uniform(0, 0.002, n), 6)
    up = rng.normal(size=(n, 3))
    acc = 9.81 * up / np.linalg.norm(up, axis=1, keepdims=True) + rng.normal(0, 0.3, (n, 3))
    gyr = rng.uniform(-3, 3, (n, 3))
    mag = rng.normal(size=(n, 3))
    mag /= np.linalg.norm(mag, axis=1, keepdims=True)
    q = Q.normalize(rng.normal(size=(n, 4)))
    return t, q, acc, gyr, mag


def write_repo(root: Path, seed: int, n: int) -> Path:
    t, q, acc, gyr, mag = random_imu(seed, n)
    path = root / "repoimu" / "TStick" / "TStick_Test09_Trial3.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(layouts.REPO_HEAD + layouts.repoimu_rows(t, q, acc, gyr, mag, fmt="%.17g"))
    return path


def load_repo(root: Path):
    return get_dataset("repoimu", root).with_options(align_body=False, level=False).load_trial("TStick_Test09_Trial3")


def write_euroc(root: Path, seed: int, n: int) -> Path:
    t, q, acc, gyr, mag = random_imu(seed, n)
    seq = root / "euroc" / "V2_02_medium"
    m = layouts.Motion(t, q, gyr, acc, mag)
    layouts.write_euroc_gt(seq, m)
    return layouts.write_imu0(seq, m)


def load_euroc(root: Path):
    return get_dataset("euroc", root).load_trial("V2_02_medium")


def write_ridi(root: Path, seed: int, n: int) -> Path:
    t, q, acc, gyr, mag = random_imu(seed, n)
    return layouts.write_ridi(root / "ridi", "tang_bag1", layouts.Motion(t, q, gyr, acc, 40 * mag))


def load_ridi(root: Path):
    return get_dataset("ridi", root).load_trial("tang_bag1")


def write_oxiod(root: Path, seed: int, n: int) -> Path:
    t, q, acc, gyr, mag = random_imu(seed, n)
    imu, _ = layouts.write_oxiod(root / "oxiod", "handbag", "data1", 2, layouts.Motion(t, q, gyr, acc, 40 * mag),
                                 Q.identity())
    return imu


def load_oxiod(root: Path):
    return get_dataset("oxiod", root).with_options(align_body=False).load_trial("handbag_data1_imu2")


ADAPTERS = {"repoimu": (write_repo, load_repo, ";", 2), "euroc": (write_euroc, load_euroc, ",", 1),
            "ridi": (write_ridi, load_ridi, ",", 1), "oxiod": (write_oxiod, load_oxiod, ",", 0)}


@SETTINGS
@given(seed=st.integers(0, 2**31), n=st.integers(3, 150))
def test_repoimu_random_valid_file_round_trips(seed, n):
    with tempfile.TemporaryDirectory() as d:
        write_repo(Path(d), seed, n)
        tr = load_repo(Path(d))
    t, q, acc, gyr, mag = random_imu(seed, n)
    assert np.array_equal(tr.t, t) and np.array_equal(tr.acc, acc) and np.array_equal(tr.gyr, gyr)
    assert np.allclose(tr.mag, 50.0 * mag, rtol=1e-15, atol=0) and np.allclose(tr.quat_ref, q, atol=1e-15)
    assert tr.meta["cleanup"]["exact_duplicate_rows_dropped"] == 0


def corrupt(path: Path, kind: str, header_lines: int, sep: str, rng: np.random.Generator) -> dict:
    """Apply one corruption; returns what a successful load must equal: {"rows": kept row indices}
    or {} when a load must fail."""
    lines = path.read_text().splitlines(keepends=True)
    head, body = lines[:header_lines], lines[header_lines:]
    k = int(rng.integers(len(body)))
    n_fields = len(body[k].rstrip("\n").rstrip(sep).split(sep))
    j = int(rng.integers(n_fields))
    if kind == "truncate":
        text = "".join(lines)
        start = len("".join(head))
        cut = int(rng.integers(start + 1, len(text)))
        path.write_text(text[:cut])
        complete = text[start:cut].count("\n")
        return {"rows": list(range(complete))}
    if kind == "dup_row":
        body.insert(k, body[k])
        path.write_text("".join(head + body))
        return {"rows": list(range(len(body) - 1)), "dropped": 1}
    if kind == "swap_rows":
        if len(body) < 2 or not head:
            # OxIOD's syn/ Time column carries ~3 significant digits (the same value on every row),
            # so a reordering of rows cannot be detected from the file itself
            return {"skip": True}
        k = min(k, len(body) - 2)
        body[k], body[k + 1] = body[k + 1], body[k]
        path.write_text("".join(head + body))
        return {}
    if kind == "drop_header":
        if not head:
            return {"skip": True}                          # a headerless layout (OxIOD)
        path.write_text("".join(body))
        return {}
    cells = body[k].rstrip("\n").split(sep)
    if kind == "garbage":
        cells[j] = str(rng.choice(["abc", "1.2.3", "--5", "0x1G", "n/a", "12e", "inf!"]))
    elif kind == "blank_cell":
        cells[j] = ""
    elif kind == "delete_cell":
        del cells[j]
    body[k] = sep.join(cells) + "\n"
    path.write_text("".join(head + body))
    return {}


@SETTINGS
@given(seed=st.integers(0, 2**31), n=st.integers(3, 80), adapter=st.sampled_from(sorted(ADAPTERS)),
       kind=st.sampled_from(CORRUPTIONS))
def test_corrupted_csv_fails_clearly_or_loads_exactly_the_intact_rows(seed, n, adapter, kind):
    write, load, sep, header_lines = ADAPTERS[adapter]
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        path = write(root, seed, n)
        original = load(root)
        expect = corrupt(path, kind, header_lines, sep, rng)
        if expect.get("skip"):
            return
        text = path.read_bytes() if path.exists() else b""   # the corrupted file, before the folder goes
        try:
            tr = load(root)
        except (DatasetFormatError, TrialValidationError) as exc:
            msg = str(exc)
            assert path.name in msg or original.name in msg, msg
            assert "field '" in msg
            return
        except FileNotFoundError as exc:                  # DataNotFoundError: names the path
            assert path.name in str(exc) or str(path.parent) in str(exc)
            return
    # it loaded: only with a recorded clean-up, and only to exactly the intact data
    if adapter == "ridi" and kind in ("garbage", "blank_cell"):
        # RIDI files carry columns imubench does not read (index, linacce, grav, pos, rv): a bad
        # cell there is harmless, and everything that is read must be unchanged
        for key in ("t", "gyr", "acc", "mag", "quat_ref"):
            assert np.array_equal(getattr(tr, key), getattr(original, key), equal_nan=True), (kind, key)
        return
    assert "rows" in expect, f"{kind} on {adapter} loaded without error"
    rows = expect["rows"]
    assert tr.n == len(rows)
    for key in ("t", "gyr", "acc"):
        assert np.array_equal(getattr(tr, key), getattr(original, key)[rows]), key
    assert np.allclose(tr.quat_ref, original.quat_ref[rows], equal_nan=True, atol=1e-15)
    cleanup = {**tr.meta.get("cleanup", {}), **tr.meta.get("reference", {})}
    if kind == "dup_row":
        assert 1 in (cleanup.get("exact_duplicate_rows_dropped"), cleanup.get("imu_exact_duplicate_rows_dropped"))
    if kind == "truncate" and len(rows) < original.n:
        assert text.endswith(b"\n") or cleanup.get("unterminated_last_line_dropped") == 1


def test_ridi_csv_written_by_pandas_reads_back(tmp_path):
    """The unnamed first column of pandas' to_csv is ignored; float ns timestamps are exact."""
    t, q, acc, gyr, mag = random_imu(5, 50)
    path = layouts.write_ridi(tmp_path / "ridi", "ma_hand3", layouts.Motion(t, q, gyr, acc, 40 * mag))
    df = pd.read_csv(path)
    assert df.columns[0].startswith("Unnamed") and list(df.columns[1:]) == layouts.RIDI_COLUMNS
    tr = get_dataset("ridi", tmp_path).load_trial("ma_hand3")
    assert np.allclose(tr.t, t - t[0], atol=1e-9)
