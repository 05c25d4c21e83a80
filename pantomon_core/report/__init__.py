"""What a person reads: the verdict's words, figures of a test and the self-contained HTML report."""
