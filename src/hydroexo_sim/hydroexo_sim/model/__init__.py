"""The exoskeleton model: parameters (:class:`ExoParams`), equations (:mod:`.equations`), numerics (:class:`ExoModel`)."""
from .exo_model import ExoModel, WorkspaceError
from .params import BETA_NAMES, ExoParams

__all__ = ["ExoModel", "ExoParams", "WorkspaceError", "BETA_NAMES"]
