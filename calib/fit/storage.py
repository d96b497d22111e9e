"""Study storage: an optuna RDB (SQLite file by default, any SQLAlchemy URL).

* ``resolve_url(None)`` -> ``sqlite:///calibration.db`` in the current folder; a bare path is
  taken as a SQLite file.
* :func:`open_storage` builds an ``optuna.storages.RDBStorage`` with a heartbeat (a running
  trial writes a heartbeat every ``heartbeat_s``; one silent for ``grace_s`` is failed by the
  next worker that starts a trial, and :class:`~optuna.storages.RetryFailedTrialCallback`
  enqueues it again, so a worker killed mid-trial loses nothing but that trial's progress).
  An unreachable server or a bad URL raises :class:`StorageError` (one line).
* :func:`create_or_load` creates the study or joins it; the study's definition (targets,
  search space, scale, card, sampler) is kept in the study's user attributes and a rerun whose
  definition differs is refused.
* Frames: ``frames_dir(url, study)``: ``<storage dir>/<study>/`` for SQLite files, else
  ``$CALIB_FRAMES_DIR/<study>`` or ``./calib_frames/<study>`` (workers on other machines keep
  their frames locally; the report shows those it can find).
"""
from __future__ import annotations

import json
import os
import re

from calib.errors import MeasurementError

__all__ = ["quiet_optuna", "StorageError", "StudyMismatchError", "resolve_url", "open_storage", "create_or_load",
           "load_existing", "frames_dir", "redact"]


class StorageError(MeasurementError):
    """Storage URL unusable or unreachable (one line)."""


class StudyMismatchError(MeasurementError):
    """An existing study was made with other targets / settings."""


def resolve_url(url: str | None) -> str:
    """The SQLAlchemy URL of a ``--storage`` value: None = ``sqlite:///calibration.db`` in the
    working folder, a plain path = a SQLite file, ``postgresql://`` = PostgreSQL through the
    driver the ``postgres`` extra installs (psycopg 3) unless psycopg2 is the one present."""
    if not url:
        return "sqlite:///" + os.path.abspath("calibration.db")
    if "://" not in url:
        return "sqlite:///" + os.path.abspath(url)
    for plain in ("postgresql://", "postgres://"):
        if url.startswith(plain) and _postgres_driver() == "psycopg":
            return "postgresql+psycopg://" + url[len(plain):]
    return url


def _postgres_driver() -> str | None:
    """The PostgreSQL driver that is installed: psycopg2 (SQLAlchemy's default for a plain
    ``postgresql://``), else psycopg (3), else None."""
    import importlib.util

    for name in ("psycopg2", "psycopg"):
        if importlib.util.find_spec(name) is not None:
            return name
    return None


def redact(url: str) -> str:
    return re.sub(r"://([^:/@]+):[^@]*@", r"://\1:***@", url)


def sqlite_path(url: str) -> str | None:
    if url.startswith("sqlite:///"):
        return url[len("sqlite:///"):]
    return None


def check_sqlite(url: str) -> None:
    """The checks of a sqlite storage that write nothing (folder exists, file is SQLite)."""
    p = sqlite_path(resolve_url(url))
    if p is not None:
        d = os.path.dirname(os.path.abspath(p))
        if not os.path.isdir(d):
            raise StorageError(f"storage folder {d!r} does not exist")
        if os.path.exists(p) and os.path.getsize(p) > 0:
            with open(p, "rb") as fh:
                if fh.read(16) != b"SQLite format 3\x00":
                    raise StorageError(f"storage file {p!r} is not a SQLite database")


def open_storage(url: str | None, heartbeat_s: int = 60, grace_s: int | None = None, retries: int = 3):
    import optuna
    import sqlalchemy

    url = resolve_url(url)
    p = sqlite_path(url)
    check_sqlite(url)
    engine_kwargs = {}
    if p is None:
        engine_kwargs = {"pool_pre_ping": True, "connect_args": _connect_args(url)}
    else:
        engine_kwargs = {"connect_args": {"timeout": 60}}
    try:
        eng = sqlalchemy.create_engine(url, **engine_kwargs)
        with eng.connect():
            pass
        eng.dispose()
    except ModuleNotFoundError as e:
        raise StorageError(f"storage {redact(url)}: database driver missing ({e.name}); "
                           f"install it (PostgreSQL: pip install 'regolith-anchor[postgres]')") from None
    except Exception as e:  # sqlalchemy.exc.* and driver errors
        msg = " ".join(str(getattr(e, "orig", None) or e).split())[:200]
        raise StorageError(f"storage {redact(url)} is unreachable: {msg}") from None
    grace = grace_s if grace_s is not None else (2 * heartbeat_s if heartbeat_s else None)
    retry = optuna.storages.RetryFailedTrialCallback(max_retry=retries) if heartbeat_s else None
    try:
        return optuna.storages.RDBStorage(
            url, engine_kwargs=engine_kwargs, heartbeat_interval=heartbeat_s, grace_period=grace,
            failed_trial_callback=retry)
    except Exception as e:
        msg = " ".join(str(e).split())[:200]
        raise StorageError(f"storage {redact(url)} cannot be used: {msg}") from None


def _connect_args(url: str) -> dict:
    if url.startswith("postgresql"):
        return {"connect_timeout": 10}
    if url.startswith("mysql"):
        return {"connect_timeout": 10}
    return {}


def frames_dir(url: str, study: str) -> str:
    """The folder of a study's rendered trial frames, made if missing: ``<db>_frames/<study>``
    beside a SQLite file; for a database server ``$CALIB_FRAMES_DIR/<study>`` (a folder every
    worker shares), else ``./calib_frames/<study>``."""
    p = sqlite_path(resolve_url(url))
    base = os.path.splitext(os.path.abspath(p))[0] + "_frames" if p else \
        os.environ.get("CALIB_FRAMES_DIR") or os.path.abspath("calib_frames")
    d = os.path.join(base, study)
    os.makedirs(d, exist_ok=True)
    return d


DEFINITION_KEYS = ("targets_core", "model", "space", "sim", "card_in_contact_free", "sampler")
#: what a definition written before a key existed means by it (studies made before --model: bonded)
_DEFINITION_DEFAULTS = {"model": "bonded"}


def create_or_load(storage, study_name: str, definition: dict, sampler, directions=None):
    """Create the study (storing ``definition``) or join an existing one with the same
    definition; a different one raises :class:`StudyMismatchError`."""
    import optuna

    names = [s.study_name for s in optuna.study.get_all_study_summaries(storage)]
    if study_name in names:
        study = optuna.load_study(study_name=study_name, storage=storage, sampler=sampler)
        old = study.user_attrs.get("definition")
        if old is None:
            raise StudyMismatchError(f"study {study_name!r} exists but was not made by calib fit")
        diff = _first_difference(old, definition)
        if diff:
            raise StudyMismatchError(f"study {study_name!r} exists with other {diff}; "
                                     f"use another --study name (or the original settings)")
        return study, False
    study = optuna.create_study(storage=storage, study_name=study_name, sampler=sampler,
                                direction="minimize", load_if_exists=True)
    if study.user_attrs.get("definition") is None:
        study.set_user_attr("definition", definition)
    else:  # another worker created it at the same time
        diff = _first_difference(study.user_attrs["definition"], definition)
        if diff:
            raise StudyMismatchError(f"study {study_name!r} exists with other {diff}")
    return study, True


def load_existing(storage, study_name: str | None):
    """Load a study for a worker or a report; None picks the only study in the storage."""
    import optuna

    names = [s.study_name for s in optuna.study.get_all_study_summaries(storage)]
    if study_name is None:
        if len(names) != 1:
            raise StorageError(f"give --study: the storage holds {len(names)} studies"
                               + (f" ({', '.join(names[:5])})" if names else ""))
        study_name = names[0]
    if study_name not in names:
        raise StorageError(f"no study {study_name!r} in the storage"
                           + (f" (it holds: {', '.join(names[:5])})" if names else " (it is empty)"))
    study = optuna.load_study(study_name=study_name, storage=storage)
    if study.user_attrs.get("definition") is None:
        raise StudyMismatchError(f"study {study_name!r} was not made by calib fit")
    return study


def _first_difference(old: dict, new: dict) -> str | None:
    labels = {"targets_core": "targets", "model": "--model (search-space preset)", "space": "search space", "sim": "simulation settings",
              "card_in_contact_free": "input card (particles, walls)", "sampler": "sampler"}
    for k in DEFINITION_KEYS:
        dflt = _DEFINITION_DEFAULTS.get(k)
        if json.dumps(old.get(k, dflt), sort_keys=True) != json.dumps(new.get(k, dflt), sort_keys=True):
            return labels[k]
    return None


def quiet_optuna() -> None:
    """Silence optuna's info logging and its experimental / future warnings."""
    import warnings

    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    for cat in (FutureWarning, getattr(optuna.exceptions, "ExperimentalWarning", FutureWarning)):
        warnings.filterwarnings("ignore", category=cat, module="optuna")
    warnings.filterwarnings("ignore", message=".*(deprecated|experimental).*")
