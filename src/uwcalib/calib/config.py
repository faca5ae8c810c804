"""The options of a calibration: one checked, typed, immutable record.

:func:`uwcalib.calibrate` builds a :class:`CalibrationConfig` from its keyword arguments (an
unknown name or a bad value is an :class:`~uwcalib.errors.InputError` naming it) and hands it to
the pipeline (:mod:`uwcalib.pipeline`). Every re-run the pipeline does — the second pass of
``reject_outliers`` / ``drop_flagged``, each fold of ``validate``, each candidate of
``model="auto"`` — is the same config with one field replaced, never a hand-made copy.
"""

from __future__ import annotations

from collections.abc import Mapping

from dataclasses import dataclass, fields, replace

import numpy as np

from ..core.errors import InputError
from .. import models
from ..models import get_model
from .objective import METRICS
from .search_space import COORDINATES

OBJECTIVES = ("fixed", "refit")
INITS = ("zhang", "none")
LOSSES = ("linear", "soft_l1", "huber", "cauchy")
#: ``"none"``: every corner counts the same (OpenCV); ``"detector"``: weighted by the detector's
#: per-corner σ (:func:`uwcalib.refine.corner_weights`)
WEIGHTS = ("none", "detector")


#: the largest population (each member costs a scoring of every corner per iteration)
MAX_POPULATION = 100_000


def _is_number(value) -> bool:
    """A real number: not a string ``"1"``, not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _names(option: str, value) -> tuple[str, ...]:
    """``fix`` / ``free``: one parameter name or several (a list, a tuple, a set), as a tuple."""
    names = (value,) if isinstance(value, str) else () if value is None else value
    if not isinstance(names, (list, tuple, set, frozenset)) or not all(isinstance(n, str) for n in names):
        raise InputError(f"{option} {value!r}: give a parameter name or a list of names")
    return tuple(names)


@dataclass(frozen=True)
class CalibrationConfig:
    """What to do (see :func:`uwcalib.calibrate` for each option's meaning).

    ``init=None`` means the model's default: ``"zhang"`` (OpenCV's closed-form calibration) for
    the pinhole models, ``"none"`` (a global search from the image size alone) for the fisheye
    models. ``objective=None``: ``"fixed"`` with a Zhang start, ``"refit"`` without one.
    ``bounds=None``: ``"tight"`` around a Zhang start, ``"fov"`` without one.
    """

    model: str = "opencv5"
    #: ``None``: ``"orsma"`` for a lens, ``"none"`` (no search: the start refined by LM) for a housing
    optimizer: str | None = None
    iterations: int | None = 500
    population: int = 30
    seed: int = 0
    metric: str = "mean"
    bounds: object = None
    max_evaluations: int | None = None
    coordinates: str = "centred"
    include_start: bool = True
    optimizer_options: tuple = ()
    objective: str | None = None
    init: str | None = None
    fix: tuple[str, ...] = ()
    refine: bool = True
    never_worse: bool = True
    loss: str = "linear"
    loss_scale: float = 1.0
    #: corner weights in the joint refinement: ``"none"`` or ``"detector"`` (:data:`WEIGHTS`)
    weights: str = "none"
    reject_outliers: bool = False
    outlier_threshold: float = 3.0
    drop_flagged: bool = False
    validate: str | None = None
    #: the candidates of ``model="auto"``, and the folds it compares them on
    auto_models: tuple[str, ...] = ("opencv5", "opencv8", "kb4", "ds")
    auto_validate: str = "kfold:4"
    #: a refractive housing around the lens ``model``: ``"flat"``, ``"dome"`` (:mod:`uwcalib.models.housing`)
    housing: str | None = None
    #: the port's known geometry, (name, value) pairs (lengths in the board's unit); the rest default
    port: tuple = ()
    #: the port parameters to estimate (names or :data:`~uwcalib.models.housing.ALIASES`);
    #: empty: :data:`~uwcalib.models.housing.DEFAULT_FREE` (``DEFAULT_FREE_WITH_AIR`` with ``air``)
    free: tuple[str, ...] = ()
    #: views of the same camera in air (:class:`~uwcalib.observations.Observations`): a joint
    #: air + water housing fit, the lens in common
    air: object = None
    #: leave-one-view-out refits for the standard deviations (as well as the Jacobian's)
    jackknife: bool = False

    @classmethod
    def build(cls, base: "CalibrationConfig | None" = None, **options) -> "CalibrationConfig":
        """``base`` (default: the defaults) with ``options`` replaced, checked."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - names)
        if unknown:
            raise InputError(f"calibrate: unknown option {unknown[0]!r} (options: {', '.join(sorted(names))})")
        if "optimizer_options" in options:
            value = options["optimizer_options"]
            if value is not None and not isinstance(value, Mapping):
                raise InputError(f"optimizer_options {value!r}: give a mapping of option names to values (a dict)")
            options["optimizer_options"] = tuple(sorted(dict(value or {}).items()))
        for name in ("fix", "free"):
            if name in options:
                options[name] = _names(name, options[name])
        if "port" in options:
            if options["port"] is not None and not isinstance(options["port"], (Mapping, tuple, list)):
                raise InputError(f"port {options['port']!r}: expected a mapping of port parameter names to values")
            options["port"] = tuple(sorted(dict(options["port"] or {}).items()))
        config = replace(base or cls(), **options)
        config.check()
        return config

    def replace(self, **changes) -> "CalibrationConfig":
        return replace(self, **changes)

    def check(self) -> None:
        from .. import optim

        for name in ("include_start", "refine", "never_worse", "reject_outliers", "drop_flagged", "jackknife"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise InputError(f"{name} {getattr(self, name)!r}: give True or False")

        if "+" in str(self.model):
            lens, _, port = str(self.model).partition("+")
            raise InputError(f"model {self.model!r}: give the lens and the port apart (model={lens!r}, housing={port!r})")
        if self.model not in models.MODEL_NAMES:  # read here: register() adds names
            raise InputError(f"model {self.model!r}: choose one of {', '.join(models.MODEL_NAMES)}")
        if self.optimizer is not None and self.optimizer not in ("zhang", "none", *optim.ALGORITHMS):
            raise InputError(f"optimizer {self.optimizer!r}: choose one of zhang, none, {', '.join(optim.ALGORITHMS)}")
        if self.metric not in METRICS:
            raise InputError(f"metric {self.metric!r}: choose one of {', '.join(METRICS)}")
        if self.coordinates not in COORDINATES:
            raise InputError(f"coordinates {self.coordinates!r}: choose one of {', '.join(COORDINATES)}")
        if self.objective is not None and self.objective not in OBJECTIVES:
            raise InputError(f"objective {self.objective!r}: choose fixed or refit")
        if self.init is not None and self.init not in INITS:
            raise InputError(f"init {self.init!r}: choose zhang or none")
        if self.init == "none" and self.objective == "fixed":
            raise InputError("init='none' needs objective='refit' (there are no Zhang poses to hold fixed)")
        if self.loss not in LOSSES:
            raise InputError(f"loss {self.loss!r}: choose one of {', '.join(LOSSES)}")
        if self.weights not in WEIGHTS:
            raise InputError(f"weights {self.weights!r}: choose one of {', '.join(WEIGHTS)}")
        if self.weights != "none" and not self.refine and self.optimizer != "zhang":
            raise InputError("weights: the corners are weighted in the joint refinement; not with refine off")
        for name in ("iterations", "max_evaluations"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, (int, np.integer)) or value < 1):
                raise InputError(f"{name} {value!r}: a positive integer, or None")
        if not isinstance(self.population, (int, np.integer)) or not 2 <= self.population <= MAX_POPULATION:
            raise InputError(f"population {self.population!r}: an integer from 2 to {MAX_POPULATION:,}")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError(f"seed {self.seed!r}: a non-negative integer")
        for name, unit in (("loss_scale", "px"), ("outlier_threshold", "robust sigmas")):
            value = getattr(self, name)
            if not (_is_number(value) and np.isfinite(value) and value > 0):
                raise InputError(f"{name} {value!r}: a positive number of {unit}")
        if self.validate is not None and self.validate != "loo" and not str(self.validate).startswith("kfold:"):
            raise InputError(f"validate {self.validate!r}: give loo or kfold:K")
        self._check_housing()
        if self.optimizer == "zhang":  # OpenCV's calibration alone: the search's options would be ignored
            defaults = CalibrationConfig()
            ignored = [n for n in ("iterations", "population", "max_evaluations", "coordinates", "include_start",
                                   "optimizer_options") if getattr(self, n) != getattr(defaults, n)]
            ignored += ["bounds"] if self.bounds not in (None, "tight") else []  # "tight": the default box's name
            if ignored:
                raise InputError(f"{ignored[0]}: not used by optimizer='zhang' (OpenCV's calibration alone); leave it "
                                 "out, or choose a search optimizer")
        if self.model == "auto" and self.fix:
            raise InputError("fix: the parameters differ between models; choose a model (not auto) to fix some")
        if self.model != "auto":
            names = self.camera_model().param_names
            bad = [n for n in self.fix if n not in names]
            if bad:
                raise InputError(f"fix {bad[0]!r}: not a parameter of {self.model} ({', '.join(names)})")
            if len(self.fix) >= len(names):
                raise InputError("fix: at least one parameter must stay free")

    def _check_housing(self) -> None:
        from ..models import HOUSINGS
        from ..models.housing import ALIASES, MAX_REFRACTIVE_INDEX, NAMES, port_vector
        from ..core.observations import Observations

        if self.housing is None:
            for name in ("port", "free", "air"):
                if getattr(self, name):
                    raise InputError(f"{name}: only with a housing (housing='flat' or 'dome')")
            return
        if self.housing not in HOUSINGS:
            raise InputError(f"housing {self.housing!r}: choose one of {', '.join(HOUSINGS)}")
        if self.model == "auto":
            raise InputError("housing: choose the lens model behind the port (not auto)")
        if get_model(self.model).opencv is None:
            raise InputError(f"housing: the lens {self.model} has no OpenCV calibration to start from; "
                             "use opencv5, opencv8 or kb4 behind a port")
        ignored = [name for name, used in (("bounds", self.bounds in (None, "tight")), ("init", self.init is None),
                                           ("objective", self.objective is None), ("refine", self.refine),
                                           ("weights", self.weights == "none"))
                   if not used]
        if ignored:
            raise InputError(f"{ignored[0]}: not an option of a housing calibration (it starts from OpenCV's fit, "
                             "searches the tight box with the refit objective when asked, and always refines)")
        try:
            port = dict(zip(NAMES[self.housing], port_vector(self.housing, dict(self.port))))  # names checked there
        except (TypeError, ValueError) as exc:
            raise InputError(f"port: every value must be a number ({exc})") from None
        for name, value in port.items():
            if not np.isfinite(value):
                raise InputError(f"port {name} {value:g}: not a finite number")
            if name.startswith("n_") and not 1.0 <= value <= MAX_REFRACTIVE_INDEX:
                raise InputError(f"port {name} {value:g}: a refractive index is between 1 and {MAX_REFRACTIVE_INDEX:g}")
            if (name.startswith("r_") or name in ("port_distance", "glass_thickness")) and not value > 0:
                raise InputError(f"port {name} {value:g}: must be positive")
        if self.housing == "flat" and port["port_tilt_x"] ** 2 + port["port_tilt_y"] ** 2 >= 1.0:
            raise InputError(f"port tilt ({port['port_tilt_x']:g}, {port['port_tilt_y']:g}): the normal's x, y "
                             "components must have x² + y² < 1")
        if self.housing == "dome":
            if not port["r_outer"] > port["r_inner"]:
                raise InputError(f"port r_outer {port['r_outer']:g}: must exceed r_inner {port['r_inner']:g}")
            if np.hypot(port["dome_x"], np.hypot(port["dome_y"], port["dome_z"])) >= port["r_inner"]:
                raise InputError("port dome centre: the camera must be inside the dome (|centre| < r_inner)")
        own_aliases = [a for a, names in ALIASES.items() if set(names) <= set(NAMES[self.housing])]
        for name in self.free:
            if name not in NAMES[self.housing] and not (name in ALIASES and name in own_aliases):
                raise InputError(f"free {name!r}: not a parameter of the {self.housing} port "
                                 f"({', '.join(NAMES[self.housing])}; or {', '.join(own_aliases)})")
        if self.air is not None and not isinstance(self.air, Observations):
            raise InputError(f"air: expected uwcalib.Observations, got {type(self.air).__name__}")

    # --- the defaults that depend on the model -------------------------------------------------
    def camera_model(self):
        """The model calibrated: the lens, or the lens behind the housing."""
        from ..models import housing_model

        return housing_model(self.model, self.housing)

    def optimizer_for(self, model) -> str:
        if self.optimizer is not None:
            return self.optimizer
        return "none" if get_model(model).housing is not None else "orsma"

    def init_for(self, model) -> str:
        if self.init is not None:
            return self.init
        return "zhang" if get_model(model).opencv == "pinhole" else "none"

    def objective_for(self, init: str) -> str:
        if self.objective is not None:
            return self.objective
        return "fixed" if init == "zhang" else "refit"

    def free_mask(self, model) -> np.ndarray:
        """(D,) the parameters the calibration may change: every lens parameter not in ``fix``; a
        port's, those in ``free`` (or its defaults), not in ``fix``."""
        model = get_model(model)
        free = np.array([n not in self.fix for n in model.param_names])
        if model.housing is not None:
            from ..models.housing import ALIASES, DEFAULT_FREE, DEFAULT_FREE_WITH_AIR

            default = (DEFAULT_FREE if self.air is None else DEFAULT_FREE_WITH_AIR)[model.housing]
            named = [a for n in (self.free or default) for a in ALIASES.get(n, (n,))]
            free[model.n_lens:] &= np.array([n in named for n in model.param_names[model.n_lens:]])
        return free
