"""The episode dataset: schema, Parquet + JSON reader and writer, validation."""

from imureach.data.board import Board
from imureach.data.dataset import Dataset, DatasetError, NoTorsoBandError, read_dataset, write_dataset
from imureach.data.meta import DatasetMeta
from imureach.data.schema import IMU_CHANNELS, SCHEMA_VERSION, TORSO_CHANNELS

__all__ = [
    "Board",
    "Dataset",
    "DatasetError",
    "DatasetMeta",
    "IMU_CHANNELS",
    "NoTorsoBandError",
    "SCHEMA_VERSION",
    "TORSO_CHANNELS",
    "read_dataset",
    "write_dataset",
]
