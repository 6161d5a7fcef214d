"""The episode dataset: schema, Parquet + JSON reader and writer, validation."""

from imureach.data.board import Board
from imureach.data.dataset import Dataset, DatasetError, read_dataset, write_dataset
from imureach.data.meta import DatasetMeta
from imureach.data.schema import IMU_CHANNELS, SCHEMA_VERSION

__all__ = [
    "Board",
    "Dataset",
    "DatasetError",
    "DatasetMeta",
    "IMU_CHANNELS",
    "SCHEMA_VERSION",
    "read_dataset",
    "write_dataset",
]
