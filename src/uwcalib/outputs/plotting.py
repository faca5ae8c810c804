"""matplotlib for files only: the Agg backend, text never parsed as mathtext."""


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # file names and labels are text, never mathtext: a `$...$` in a name must not be parsed
    matplotlib.rcParams["text.parse_math"] = False
    return plt
