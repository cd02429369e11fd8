"""``warehouse-bench replay``: recordings played side by side in one self-contained page.

* :mod:`~benchmarks.replay.command`: the command and the page's data.
* :mod:`~benchmarks.replay.page`: the page's HTML, CSS and JavaScript.
"""
