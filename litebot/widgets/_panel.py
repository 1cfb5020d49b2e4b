"""What every panel does once its controls, drawing callback and layout exist."""


def wire(inputs: dict, update, box, **attributes):
    """Draw once, redraw on every change of one of the ``inputs`` widgets, and hang
    ``attributes`` (the controls, the state a test reads) on the returned ``box``."""
    update()
    for control in inputs.values():
        control.observe(update, names="value")
    for name, value in attributes.items():
        setattr(box, name, value)
    return box
