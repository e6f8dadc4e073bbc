"""Materials: equations of state (``eos/``), strength models (``strength/``),
the radial return (``plasticity``), the named library (``library``)."""

from .eos import JWL, AbstractEOS, IdealGas, LinearPolynomial, MieGruneisen
from .library import LIBRARY, MATERIAL_KEYS, make_material
from .material import Material
from .strength import AbstractStrength, ElasticPlastic, Fluid

__all__ = ["AbstractEOS", "MieGruneisen", "LinearPolynomial", "JWL", "IdealGas", "AbstractStrength",
           "ElasticPlastic", "Fluid", "Material", "LIBRARY", "MATERIAL_KEYS", "make_material"]
