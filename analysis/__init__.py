"""The report pipeline: ``python -m analysis`` runs the report's studies and its list of sections
(:mod:`analysis.sections`, over the shared helpers of :mod:`analysis.text`) and writes REPORT.md.
The math it reports (equilibria, alignment, paired statistics) is the package's."""
