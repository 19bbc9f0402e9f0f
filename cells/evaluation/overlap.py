"""Overlap precision, recall and F-measure of an instance segmentation (UOIS / OSD metric).

Predicted and ground-truth objects are matched one-to-one by the Hungarian method on their
pairwise F-measure. Overlap precision = matched true-positive points / all predicted
object points; recall = matched true-positive points / all ground-truth object points;
F = their harmonic mean. ``f75`` = share of ground-truth objects whose matched F ≥ 0.75.
Reference: Xie et al., "Unseen Object Instance Segmentation for Robotic Environments"
(UOIS-Net, T-RO 2021), following Richtsfeld et al. 2012 (OSD).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclass
class OverlapScore:
    precision: float
    recall: float
    f: float
    f75: float
    objects: int
    per_object_f: list[float]

    def as_dict(self) -> dict[str, float]:
        return {"P": self.precision, "R": self.recall, "F": self.f, "f75": self.f75,
                "objects": self.objects}


def overlap_score(pred: np.ndarray, truth: np.ndarray, valid: np.ndarray | None = None
                  ) -> OverlapScore:
    """Score predicted object ids against ground-truth object ids (both > 0 = object).

    pred, truth : integer arrays of one shape; 0 marks background (and table). valid :
    bool mask of the pixels to count (NaN pixels excluded), default all.
    """
    pred = np.asarray(pred).reshape(-1)
    truth = np.asarray(truth).reshape(-1)
    if valid is not None:
        keep = np.asarray(valid).reshape(-1)
        pred, truth = pred[keep], truth[keep]
    p_ids, p_inv = np.unique(pred, return_inverse=True)
    t_ids, t_inv = np.unique(truth, return_inverse=True)
    counts = np.zeros((len(p_ids), len(t_ids)), np.int64)
    np.add.at(counts, (p_inv, t_inv), 1)
    p_obj = p_ids > 0
    t_obj = t_ids > 0
    inter = counts[np.ix_(p_obj, t_obj)].astype(np.float64)
    p_size = counts[p_obj].sum(axis=1).astype(np.float64)
    t_size = counts[:, t_obj].sum(axis=0).astype(np.float64)
    n_true = int(t_obj.sum())
    if n_true == 0 or not p_obj.any():
        return OverlapScore(0.0, 0.0, 0.0, 0.0, n_true, [0.0] * n_true)
    prec = inter / p_size[:, None]
    rec = inter / t_size[None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        fm = np.where(inter > 0, 2 * prec * rec / (prec + rec), 0.0)
    rows, cols = linear_sum_assignment(-fm)
    tp = float(inter[rows, cols].sum())
    precision = tp / p_size.sum()
    recall = tp / t_size.sum()
    f = 2 * precision * recall / (precision + recall) if tp else 0.0
    per_object = np.zeros(n_true)
    per_object[cols] = fm[rows, cols]
    return OverlapScore(precision, recall, f, float((per_object >= 0.75).mean()), n_true,
                        per_object.tolist())


def mosd_objects(labels: np.ndarray, per_object: bool) -> np.ndarray:
    """Ground-truth object ids from mOSD labels: 0–9 background and table → 0; parts
    (20, 21, … 30, …) kept apart, or merged per object (label // 10) with ``per_object``."""
    labels = np.asarray(labels)
    out = np.where(labels >= 20, labels // 10 if per_object else labels, 0)
    return out.astype(np.int64)
