# no metric files (result.json is always written)
backend: none
