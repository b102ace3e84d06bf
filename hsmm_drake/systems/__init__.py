"""Drake LeafSystems of hsmm_drake (import the submodules directly)."""
