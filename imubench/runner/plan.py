"""Planning: estimators × parameter settings × trials -> a list of jobs (nothing is loaded)."""
from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass, field, fields
from functools import cached_property
from pathlib import Path
from typing import Any

from ..core.errors import UsageError
from ..core.names import canonical_name
from ..datasets.base import get_dataset, parse_dataset_spec
from ..estimators.base import estimator_class

__all__ = ["EstimatorSpec", "TrialRef", "Job", "parse_estimator_list", "parse_set_options", "plan_jobs",
           "params_label", "split_label", "canonical_label", "merge_params", "expand_estimators", "LABEL_SEP",
           "validate_settings", "parse_dataset_options"]


LABEL_SEP = "@"
#: parameters holding a file (a checkpoint): a label shows the file's name, never the path
FILE_PARAMS = ("weights", "onnx_path")


def split_label(text: str) -> tuple[str, str]:
    """``"Madgwick@tuned"`` -> ``("madgwick", "tuned")``: the registered name (canonical) and
    the tag that tells variants of one estimator apart (``""`` for none)."""
    name, _, tag = text.strip().partition(LABEL_SEP)
    return canonical_name(name), tag.strip()


def canonical_label(text: str) -> str:
    """``"Madgwick@tuned"`` -> ``"madgwick@tuned"`` (the name part is case-insensitive)."""
    name, tag = split_label(text)
    return f"{name}{LABEL_SEP}{tag}" if tag else name


def _file_tag(value: Any) -> str:
    p = Path(str(value))
    return f"{p.parent.name}-{p.stem}" if p.stem in ("best", "last") and p.parent.name else p.stem


def params_label(name: str, params: dict[str, Any], defaults: dict[str, Any]) -> str:
    """Column label: the name, plus the parameters that differ from the defaults; a checkpoint
    file given as a parameter becomes a tag (``modela@mine`` for ``weights=…/mine.pt``)."""
    diff = {k: v for k, v in sorted(params.items()) if defaults.get(k, object()) != v}
    files = [_file_tag(diff.pop(k)) for k in FILE_PARAMS if k in diff and isinstance(diff[k], str)]
    label = name + "".join(f"{LABEL_SEP}{f}" for f in files)
    if not diff:
        return label
    return f"{label}(" + ",".join(f"{k}={v}" for k, v in diff.items()) + ")"


@dataclass(frozen=True)
class EstimatorSpec:
    """A registered estimator with one parameter setting; ``label`` names it in tables."""

    name: str
    params: tuple[tuple[str, Any], ...] = ()
    label: str = ""

    @property
    def param_dict(self) -> dict[str, Any]:
        return dict(self.params)

    @staticmethod
    def make(name: str, params: dict[str, Any] | None = None, label: str | None = None) -> EstimatorSpec:
        """``name``: a registered name, or ``NAME@TAG`` (a labelled variant: the label is kept as
        given); otherwise the label is :func:`params_label`."""
        key, tag = split_label(name)
        cls = estimator_class(key)
        cls.check_param_names(params or {}, canonical_label(name))
        defaults = cls.param_defaults()
        full = {**defaults, **(params or {})}
        label = label or (canonical_label(name) if tag else params_label(key, full, defaults))
        return EstimatorSpec(key, tuple(sorted(full.items())), label)


@dataclass(frozen=True)
class TrialRef:
    """A trial by name; loaded by the worker that runs it."""

    dataset: str
    name: str
    data_root: str | None = None
    transforms: tuple[str, ...] = ()
    #: adapter options changed for this run (``--dataset-option``), sorted ``(key, value)`` pairs
    options: tuple[tuple[str, Any], ...] = ()

    @property
    def base_key(self) -> str:
        """``dataset/name`` of the recording itself."""
        return f"{self.dataset}/{self.name}"

    @property
    def key(self) -> str:
        """Unique per transformed copy: ``dataset/name`` or ``dataset/name@t1;t2``."""
        return self.base_key + (f"@{';'.join(self.transforms)}" if self.transforms else "")


@dataclass(frozen=True)
class Job:
    """One cell of the benchmark: an estimator setting on a trial."""

    estimator: EstimatorSpec
    trial: TrialRef
    timeout_s: float | None = None
    save_estimate: bool = False
    extra: dict = field(default_factory=dict, compare=False, hash=False)

    @cached_property
    def job_id(self) -> str:
        """16 hex digits naming the job (its estimator, parameters, label variant, trial and
        transforms); computed once per instance (the fields are frozen)."""
        parts = [self.estimator.name, self.estimator.params, self.trial.dataset, self.trial.name]
        if LABEL_SEP in self.estimator.label:  # variants with equal parameters are still two jobs
            parts.append(self.estimator.label)
        if self.trial.transforms:
            parts.append(list(self.trial.transforms))
        payload = json.dumps(parts, sort_keys=True, default=str)
        return hashlib.sha1(payload.encode()).hexdigest()[:16]

    def as_dict(self) -> dict[str, Any]:
        """``dataclasses.asdict(self)`` plus ``job_id``, built field by field: asdict's recursive
        copy of every parameter tuple cost 0.17 s for the 624 jobs of a warm run."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["estimator"] = {f.name: getattr(self.estimator, f.name) for f in fields(self.estimator)}
        d["trial"] = {f.name: getattr(self.trial, f.name) for f in fields(self.trial)}
        d["extra"] = copy.deepcopy(self.extra) if self.extra else {}
        d["job_id"] = self.job_id
        return d


def _parse_value(text: str) -> Any:
    """``"0.1"`` -> 0.1, ``"true"`` -> True, ``"3"`` -> 3, anything else stays a string."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return json.loads(text)
    except ValueError:
        return text


def parse_set_options(options: tuple[str, ...] | list[str]) -> dict[str, dict[str, Any]]:
    """``["madgwick.beta=0.03", "madgwick@tuned.beta=0.05"]`` ->
    ``{"madgwick": {"beta": 0.03}, "madgwick@tuned": {"beta": 0.05}}`` (keyed by label)."""
    out: dict[str, dict[str, Any]] = {}
    for opt in options:
        lhs, eq, rhs = opt.partition("=")
        est, dot, param = lhs.rpartition(".")
        if not (eq and dot and est.strip() and param.strip()):
            raise UsageError(f"--set expects ESTIMATOR.PARAM=VALUE (or LABEL.PARAM=VALUE), got {opt!r}")
        out.setdefault(canonical_label(est), {})[param.strip()] = _parse_value(rhs)
    return out


def parse_dataset_options(options: tuple[str, ...] | list[str]) -> dict[str, dict[str, Any]]:
    """``["euroc.subtract_bias=true", "sassari.segments=true"]`` ->
    ``{"euroc": {"subtract_bias": True}, "sassari": {"segments": True}}`` (``--dataset-option``;
    values as for ``--set``)."""
    out: dict[str, dict[str, Any]] = {}
    for opt in options:
        lhs, eq, rhs = opt.partition("=")
        name, dot, key = lhs.partition(".")
        if not (eq and dot and name.strip() and key.strip()):
            raise UsageError(f"--dataset-option expects DATASET.KEY=VALUE (e.g. euroc.subtract_bias=true), got {opt!r}")
        value = _parse_value(rhs)
        if isinstance(value, (list, dict)):
            raise UsageError(f"--dataset-option {lhs}: a value is true/false, a number or a string, got {rhs!r} "
                             "(structured options belong in a catalogue entry)")
        out.setdefault(canonical_name(name.strip()), {})[key.strip()] = value
    return out


def merge_params(file_params: dict[str, dict[str, Any]], set_params: dict[str, dict[str, Any]],
                 note: Any = None) -> dict[str, dict[str, Any]]:
    """``--params`` entries updated by ``--set`` ones (``--set`` wins); ``note(text)`` is told of
    every value both give (``None``: silently)."""
    out = {canonical_label(k): dict(v) for k, v in file_params.items()}
    for label, params in set_params.items():
        have = out.setdefault(canonical_label(label), {})
        for k, v in params.items():
            if note is not None and k in have:
                note(f"--set {label}.{k}={v} overrides {have[k]!r} from --params")
            have[k] = v
    return out


def parse_estimator_list(text: str | list[str]) -> list[str]:
    """``"madgwick,Madgwick@tuned"`` -> ``["madgwick", "madgwick@tuned"]`` (labels, canonical)."""
    items = text.split(",") if isinstance(text, str) else list(text)
    return [canonical_label(s) for s in items if s.strip()]


def expand_estimators(estimators: list[str | EstimatorSpec],
                      params: dict[str, dict[str, Any]] | None = None) -> list[EstimatorSpec]:
    """Estimator items (names, ``NAME@TAG`` labels or specs) with their parameters, keyed by
    label (``params["madgwick@tuned"]`` is the variant's, ``params["madgwick"]`` the plain one's).

    Raises on a label given twice or parameters for a label that is not in the run."""
    params = {canonical_label(k): v for k, v in (params or {}).items()}
    specs: list[EstimatorSpec] = []
    items: list[str] = []
    for e in estimators:
        if isinstance(e, EstimatorSpec):
            specs.append(e)
            continue
        label = canonical_label(e)
        if label in items:
            raise UsageError(f"estimator '{label}' is listed twice; tell variants apart by a label: "
                             f"{split_label(label)[0]}@TAG")
        items.append(label)
        specs.append(EstimatorSpec.make(label, params.get(label)))
    unknown_params = set(params) - set(items) - {s.label for s in specs}
    if unknown_params:
        raise UsageError(f"parameters given for estimator(s) not in the run: {', '.join(sorted(unknown_params))}"
                         f" (estimators: {', '.join(items) or 'none'})")
    labels = [s.label for s in specs]
    twice = sorted({x for x in labels if labels.count(x) > 1})
    if twice:
        raise UsageError(f"two estimators of the run have the label {', '.join(twice)}; give them tags (NAME@TAG)")
    return specs


def validate_settings(estimators: list[str | EstimatorSpec],
                      params: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Check every parameter value of the run (``params`` keyed by label) against its estimator's
    ``param_spec`` (names are checked by :meth:`EstimatorSpec.make`); returns ``params`` coerced
    (``1`` -> ``1.0`` for a float, a list -> a tuple for a quaternion). One :class:`UsageError`
    lists every bad value."""
    out, problems = dict(params), []
    for e in estimators:
        if isinstance(e, EstimatorSpec):
            name, given = e.name, e.param_dict
        else:
            label = canonical_label(e)
            name = split_label(label)[0]
            given = params.get(label) or {}
        cls = estimator_class(name)
        known = {k: v for k, v in given.items() if k in cls.param_defaults()}
        values, bad = cls.check_param_values(known)
        problems.extend(f"{e.label if isinstance(e, EstimatorSpec) else label}.{b}" for b in bad)
        if not isinstance(e, EstimatorSpec) and label in params:
            out[label] = {**given, **values}
    if problems:
        what = "a bad parameter value" if len(problems) == 1 else f"{len(problems)} bad parameter values"
        raise UsageError(f"{what}: " + "; ".join(problems))
    return out


def options_by_dataset(datasets: list[str], dataset_options: dict[str, dict[str, Any]] | None,
                       not_in: str = "in the run") -> dict[str, dict[str, Any]]:
    """``--dataset-option`` values keyed by canonical dataset name; a :class:`UsageError` when one
    names a dataset that none of the specs ``datasets`` (``name`` or ``name:split``) selects."""
    options = {canonical_name(k): v for k, v in (dataset_options or {}).items()}
    names = {parse_dataset_spec(ds.strip())[0] for ds in datasets}
    stray = sorted(set(options) - names)
    if stray:
        raise UsageError(f"dataset options given for dataset(s) not {not_in}: {', '.join(stray)} "
                         f"(datasets: {', '.join(sorted(names)) or 'none'})")
    return options


def plan_jobs(estimators: list[str | EstimatorSpec], datasets: list[str], trials: str | None = None,
              data_root: str | None = None, params: dict[str, dict[str, Any]] | None = None,
              timeout_s: float | None = None, save_estimates: bool = False,
              transforms: list[tuple[str, ...]] | None = None,
              dataset_options: dict[str, dict[str, Any]] | None = None) -> list[Job]:
    """Expand estimators and dataset specs (``name`` or ``name:split``, ``trials`` glob) into jobs.

    Ordered trial-major, so a worker that runs one trial's jobs loads it once. Unknown names
    raise :class:`~imubench.core.names.UnknownNameError` before anything runs. ``transforms``:
    a list of transform chains (see :mod:`imubench.transforms`); every trial is run once
    per chain (``()`` = the recording as it is). ``dataset_options``: adapter options by
    dataset name (``{"euroc": {"subtract_bias": True}}``), checked here; options for a dataset
    not in the run are an error.
    """
    params = validate_settings(estimators, {canonical_label(k): v for k, v in (params or {}).items()})
    specs = expand_estimators(estimators, params)
    refs: list[TrialRef] = []
    root = str(data_root) if data_root else None
    options = options_by_dataset(datasets, dataset_options)
    for ds in datasets:
        name, split = parse_dataset_spec(ds)
        adapter = get_dataset(name, data_root, options.get(name))
        names = adapter.trials(split, trials)
        opts = tuple(sorted(options.get(name, {}).items()))
        refs.extend(TrialRef(name, n, root, options=opts) for n in names)
    seen: set[str] = set()
    unique = [r for r in refs if not (r.key in seen or seen.add(r.key))]
    chains = [tuple(c) for c in transforms] if transforms else [()]
    if any(chains):
        from ..transforms import parse_transform
        for chain in chains:
            for spec in chain:
                parse_transform(spec)  # fail on a bad spec before anything runs
    return [Job(s, TrialRef(r.dataset, r.name, r.data_root, c, r.options), timeout_s, save_estimates)
            for c in chains for r in unique for s in specs]
