"""Reading studies: the report and its claims, cross-play and ratings, attribution claims."""
