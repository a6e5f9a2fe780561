# No experiment logger (results.json and the CSV tables are still written).
{}
