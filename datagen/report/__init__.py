"""The run report: OUT/report.html."""
