"""What a run leaves behind, and the statistics computed from it.

===============  ================================================================
``record``       the record of one step, as the coupling hands it over
``writer``       ``results.h5``, streamed in chunks, and the running statistics
``summary``      ``summary.json``
``plots``        the run's figures
``statistics``   PSDs (Welch, fractional-octave), RMS, extremes
``checkpoint``   checkpoints of a run, and resuming from them
``provenance``   the commit and package versions a result was computed with
===============  ================================================================
"""
