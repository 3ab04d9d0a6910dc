"""The FMUs as the orchestrator handles them: building the shipped ones with pythonfmu and keeping
them in a cache (``build``), and loading, instantiating and calling any FMU through fmpy
(``instance``)."""
