# metrics.csv only
backend: csv
