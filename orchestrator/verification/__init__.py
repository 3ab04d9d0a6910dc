"""Verification of the model against independent references (``vtim validate``).

================  ===============================================================
``references``    closed forms and second methods (BOEF, Frýba, layered track, …)
``experiments``   the numerical experiments run on the model for each case
``suite``         the cases: what each computes, checks and draws
``registry``      the cases' sizes and tolerances, ``CASES``
``report``        the result types, the tables and the Markdown report
``cli``           the ``vtim validate`` command
================  ===============================================================
"""
