"""Speed measurements, printed as ratios against peers measured in the same run."""
