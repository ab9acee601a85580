"""Every adapter hands out C-contiguous float64 arrays (bool for eval_mask), so the compiled
estimators read a trial's samples without copying them (BROAD's MAT/HDF5 readers give Fortran
order; the Trial schema converts). One fixture per registered adapter, written in its published
layout; real BROAD and RepoIMU trials too when ../shared/data is present."""
import numpy as np
import published_layouts as layouts
import pytest

from imubench.core.trial import Trial
from imubench.datasets import get_dataset, load_dataset
from imubench.datasets.base import list_datasets

FLOAT_FIELDS = ("t", "gyr", "acc", "mag", "quat_ref")


def assert_c_layout(tr: Trial) -> None:
    for key in FLOAT_FIELDS:
        arr = getattr(tr, key)
        if arr is None:
            continue
        assert arr.dtype == np.float64, (tr.key, key, arr.dtype)
        assert arr.flags.c_contiguous and arr.flags.owndata, (tr.key, key, arr.flags)
    assert tr.eval_mask.dtype == bool and tr.eval_mask.flags.c_contiguous, tr.key


def _broad(root, fmt):
    layouts.write_broad(root / "broad", "07_undisturbed_fast_rotation_B", layouts.motion(285.714, 6.0, seed=5),
                        285.714, fmt)
    return "07_undisturbed_fast_rotation_B"


def _repoimu(root):
    layouts.write_repoimu_tstick(root / "repoimu", "TStick_Test08_Trial1", layouts.motion(100.0, 8.0, seed=3),
                           layouts.rotation((1, 0.1, -0.2), 2.7))
    return "TStick_Test08_Trial1"


def _sassari(root):
    layouts.write_sassari(root / "sassari", "medium_v4", layouts.motion(100.0, 8.0, seed=3))
    return f"medium_v4_{layouts.SASSARI_UNITS[0]}"


def _oxiod(root):
    layouts.write_oxiod(root / "oxiod", "slow walking", "data2", 3, layouts.motion(100.0, 8.0, seed=3),
                  layouts.rotation((0.05, 0.02, 1.0), 178.0))
    return "slow_walking_data2_imu3"


def _ridi(root):
    layouts.write_ridi(root / "ridi", "hang_leg2", layouts.motion(200.0, 8.0, seed=6))
    return "hang_leg2"


def _ronin(root):
    layouts.write_ronin(root / "ronin", "unseen_subjects_test_set", "a043_2", layouts.motion(200.0, 8.0, seed=7),
                        start_frame=150)
    return "a043_2"


def _euroc(root):
    m = layouts.motion(400.0, 8.0, seed=8)
    seq = root / "euroc" / "V1_02_medium"
    layouts.write_imu0(seq, m.take(slice(0, None, 2)))
    layouts.write_euroc_gt(seq, m.take(slice(401, None, 2)))
    return "V1_02_medium"


def _tumvi(root):
    m = layouts.motion(600.0, 8.0, seed=9)
    seq = root / "tumvi" / "dataset-room3_512_16"
    layouts.write_imu0(seq, m.take(slice(0, None, 3)))
    layouts.write_tumvi_mocap(seq, m.take(slice(0, None, 5)))
    return "room3"


#: adapter -> (writer of one fixture trial under a data root -> its trial name)
WRITERS = {
    "broad-hdf5": lambda root: _broad(root, "hdf5"),
    "broad-mat": lambda root: _broad(root, "mat"),
    "broad-mat73": lambda root: _broad(root, "mat73"),
    "repoimu": _repoimu, "sassari": _sassari, "oxiod": _oxiod, "ridi": _ridi, "ronin": _ronin,
    "euroc": _euroc, "tumvi": _tumvi,
    "synthetic": lambda root: get_dataset("synthetic").trial_names()[0],
}


def test_every_registered_adapter_has_a_layout_case():
    assert {k.split("-")[0] for k in WRITERS} == set(list_datasets())


@pytest.mark.parametrize("case", sorted(WRITERS))
def test_adapter_hands_out_c_contiguous_float64(tmp_path, case):
    name = WRITERS[case](tmp_path)
    tr = get_dataset(case.split("-")[0], tmp_path).load_trial(name)
    assert_c_layout(tr)


def test_trial_converts_fortran_order_and_keeps_values():
    n = 50
    rng = np.random.default_rng(1)
    q = np.asfortranarray(np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))
    gyr = np.asfortranarray(rng.normal(0, 0.1, (n, 3)))
    acc = np.asfortranarray(np.tile([0.0, 0.0, 9.81], (n, 1)) + rng.normal(0, 0.01, (n, 3)))
    mag = np.asfortranarray(np.tile([0.0, 20.0, -40.0], (n, 1)).astype(np.float32))
    mask = np.zeros(2 * n, bool)[::2]                      # a strided (non-contiguous) view
    tr = Trial(dataset="d", name="f", t=np.arange(n) / 100.0, fs=100.0, gyr=gyr, acc=acc, mag=mag, quat_ref=q,
               eval_mask=mask)
    assert_c_layout(tr)
    assert np.array_equal(tr.gyr, gyr) and np.array_equal(tr.acc, acc) and np.array_equal(tr.mag, mag)
    assert mask.flags.writeable                             # the caller's mask is not frozen


def test_compiled_estimate_passes_the_trials_own_arrays_to_the_kernel(synthetic_trials):
    """estimate() = the kernel plus nothing: no copy of the sample arrays on the way in."""
    from imubench.estimators.classical.madgwick import Madgwick9D, madgwick_kernel

    seen = {}

    def spy(gyr, acc, mag, dt, starts, q0, params, out):
        seen.update(gyr=gyr, acc=acc, mag=mag)
        madgwick_kernel(gyr, acc, mag, dt, starts, q0, params, out)

    class Spied(Madgwick9D):
        kernel = staticmethod(spy)

    tr = synthetic_trials[0]
    q = Spied().estimate(tr)
    assert seen["gyr"] is tr.gyr and seen["acc"] is tr.acc and seen["mag"] is tr.mag
    assert np.array_equal(q, Madgwick9D().estimate(tr))


def test_real_broad_and_repoimu_trials_are_c_contiguous(shared_data):
    for ds, pattern in (("broad", "0[1-3]_*"), ("repoimu", "TStick_Test0[1-2]*")):
        trials = load_dataset(ds, data_root=shared_data, trials=pattern)
        assert trials, (ds, pattern)
        for tr in trials:
            assert_c_layout(tr)
