"""Tables and figures of the pipelines' results."""
