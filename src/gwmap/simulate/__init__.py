"""Forward models (full-wave, ray) and the acquisition that drives them."""

from .registry import MODELS, get_model

__all__ = ["MODELS", "get_model"]
