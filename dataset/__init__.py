"""The one labelled-data format (docs/DATASET.md): records, loader, checker, writer."""

from wheelintent.dataset.format import (
    FAMILIES,
    INDICATORS,
    LABELS,
    POSES,
    ClipRecord,
    Dataset,
    DatasetError,
    FrameRecord,
    FrameRef,
    Problem,
    SequenceRecord,
    load_dataset,
    load_datasets,
    scan_dataset,
)
from wheelintent.dataset.io import ImageReadError, read_image, read_window
from wheelintent.dataset.writer import DatasetWriter

__all__ = [
    "FAMILIES",
    "INDICATORS",
    "LABELS",
    "POSES",
    "ClipRecord",
    "Dataset",
    "DatasetError",
    "DatasetWriter",
    "FrameRecord",
    "FrameRef",
    "ImageReadError",
    "Problem",
    "SequenceRecord",
    "load_dataset",
    "load_datasets",
    "read_image",
    "read_window",
    "scan_dataset",
]
