"""Evaluation metrics: surface / sharp-edge sampling, nearest neighbours, CD, F1, F1-Sharp, ANC, and the
grid-scale sharp-edge F1 (tolerance in voxels)."""

from topomesh.metrics.intersections import self_intersecting_faces, self_intersection_fraction
from topomesh.metrics.knn import nearest, nn_kdtree, nn_torch
from topomesh.metrics.mesh_metrics import (
    METRIC_KEYS,
    WORST,
    MetricSettings,
    chamfer_f1_anc,
    evaluate,
    gt_bbox_transform,
    sharp_f1,
    worst_values,
)
from topomesh.metrics.sampling import (
    DEFAULT_SHARP_ANGLE,
    EdgeAngles,
    SharpSamples,
    SurfaceSamples,
    edge_angles,
    merge_vertices,
    sample_sharp,
    sample_surface,
)
from topomesh.metrics.sharp_edges import grid_sharp_f1, sharp_edge_points


def __getattr__(name: str):
    # MeshMetrics pulls in torchmetrics (~2 s to import); the remesher only needs the plain functions
    if name == "MeshMetrics":
        from topomesh.metrics.module import MeshMetrics

        return MeshMetrics
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "DEFAULT_SHARP_ANGLE",
    "METRIC_KEYS",
    "WORST",
    "EdgeAngles",
    "MeshMetrics",
    "MetricSettings",
    "SharpSamples",
    "SurfaceSamples",
    "chamfer_f1_anc",
    "edge_angles",
    "evaluate",
    "grid_sharp_f1",
    "gt_bbox_transform",
    "merge_vertices",
    "nearest",
    "nn_kdtree",
    "nn_torch",
    "sample_sharp",
    "sample_surface",
    "self_intersecting_faces",
    "self_intersection_fraction",
    "sharp_edge_points",
    "sharp_f1",
    "worst_values",
]
