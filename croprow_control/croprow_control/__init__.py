"""Row-following controller: the paper's proportional law (plus optional PID and filtering) and its node."""
