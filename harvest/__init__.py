"""harvest: fault diagnosis and self-recovery for strawberry-harvesting robots (HarvestFlex method)."""

__version__ = "0.1.0"
