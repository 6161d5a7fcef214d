"""Where a study lives: a journal file by default (no server), or a database URL to scale out.

A journal file (Optuna's JournalStorage, file backend) is shared safely by processes on one
machine; ``sqlite:///FILE`` works too. ``postgresql://`` lets workers on any number of machines
join one study; it needs SQLAlchemy (an Optuna dependency) and a driver (the ``postgres`` extra).
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import optuna
from optuna.storages import BaseStorage, JournalStorage, RDBStorage
from optuna.storages.journal import JournalFileBackend

from imureach.errors import InputError

# postgresql:// means psycopg 3 here, whatever SQLAlchemy's own default driver is
DRIVER_MODULES = {"postgresql": "psycopg", "postgresql+psycopg": "psycopg", "postgresql+psycopg2": "psycopg2"}
INSTALL_POSTGRES = "pip install 'imureach[postgres]'"
USAGE = "a journal file path (e.g. imureach-tune/study.journal), sqlite:///FILE or postgresql://USER:PASSWORD@HOST:PORT/DB"


def redact(url: str) -> str:
    """The URL with its password hidden, for messages."""
    return re.sub(r"(://[^:/@]+):[^@]*@", r"\1:***@", url)


def open_storage(url: str, create: bool = True) -> BaseStorage:
    """The storage at ``url``; a journal file is made when missing unless ``create`` is False."""
    scheme, sep, _ = url.partition("://")
    if not sep:
        return _journal(Path(url), create)
    if scheme == "sqlite" or scheme in DRIVER_MODULES:
        return _database(url, scheme)
    raise InputError(f"storage {redact(url)!r}: unsupported scheme {scheme!r}; use {USAGE}")


def _journal(path: Path, create: bool) -> JournalStorage:
    if path.is_dir():
        raise InputError(f"storage {str(path)!r} is a folder; "
                         f"give the journal file in it, e.g. {path / 'study.journal'}")
    if not create and not path.exists():
        raise FileNotFoundError(f"{path}: no study file here; create a study with `imureach tune` (or "
                                "`imureach tune create`), or pass its --storage")
    path.parent.mkdir(parents=True, exist_ok=True)
    return JournalStorage(JournalFileBackend(str(path)))


def _database(url: str, scheme: str) -> RDBStorage:
    module = DRIVER_MODULES.get(scheme)
    if module is not None and importlib.util.find_spec(module) is None:
        install = INSTALL_POSTGRES if module == "psycopg" else "pip install psycopg2-binary"
        raise InputError(f"storage {redact(url)!r} needs the PostgreSQL driver {module}: {install}")
    engine_url = "postgresql+psycopg://" + url.partition("://")[2] if scheme == "postgresql" else url
    try:
        # pre-ping: a worker that waited on a long trial finds its pooled connection still usable
        return RDBStorage(engine_url, engine_kwargs={"pool_pre_ping": True})
    except Exception as error:  # SQLAlchemy's connection and URL errors
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise InputError(f"storage {redact(url)!r}: cannot open it ({redact(reason)}); check that the server "
                         f"runs and the URL is {USAGE.split(' or ')[-1]}") from None


def study_names(storage: BaseStorage) -> list[str]:
    return [summary.study_name for summary in optuna.get_all_study_summaries(storage, include_best_trial=False)]
