"""An imported dataset checked in memory, before anything is written.

The importers build a ``Dataset`` and validate it exactly as ``read_dataset`` will read it back
(the metadata through its JSON form, the frame table through ``validate_table``), so an invalid
input raises here and ``--out`` stays as it was: absent, or the previous dataset.
"""

from __future__ import annotations

from imureach.config import ConfigError
from imureach.data.dataset import Dataset
from imureach.data.errors import DatasetError
from imureach.data.meta import DatasetMeta
from imureach.data.validate import validate_table


def checked_dataset(dataset: Dataset, where: str, hint: str = "") -> Dataset:
    """``dataset`` as it will read back, or DatasetError naming the defect (``where``: what it was
    imported from; ``hint``: how to fix the input, appended to the message)."""
    try:
        meta = DatasetMeta.from_json(dataset.meta.to_json(), where=f"{where} (dataset.json)")
        table = validate_table(dataset.table, meta, where=where)
    except (DatasetError, ConfigError) as error:
        raise DatasetError(f"{error}{hint}; the imported dataset would not be readable, so nothing was written"
                           ) from None
    return Dataset(meta, table)
