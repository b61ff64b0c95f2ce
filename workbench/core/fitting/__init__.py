"""Fitting the reference head to a raw scan (paper §6): landmark prediction, automatic initialisation,
feature-mesh refinement and the final warp of the whole anatomy. Pure numpy/scipy/open3d, no Qt."""
from workbench.core.fitting.align import Alignment, align_scan
from workbench.core.fitting.fit import FitResult, face_mask, fit_head
from workbench.core.fitting.predict import LandmarkPrediction, predict_landmarks
from workbench.core.fitting.refine import FeatureMeshes, IterationRecord

__all__ = ["Alignment", "align_scan", "FitResult", "face_mask", "fit_head", "LandmarkPrediction",
           "predict_landmarks", "FeatureMeshes", "IterationRecord"]
