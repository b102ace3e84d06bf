"""A helper shared by the monitors' query methods."""


def own_context(system, context):
    """``system``'s context, given either that context or the root context of a diagram
    containing the system."""
    try:
        system.ValidateContext(context)
        return context
    except (RuntimeError, ValueError):
        return system.GetMyContextFromRoot(context)
