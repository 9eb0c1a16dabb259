# Operations on the node's obstacles, applied in order and as a whole (one bad entry: none
# applies). Published on the node's ~/obstacles topic (reliable, transient local): publish a
# whole scene in one message (REMOVE "" first, then every ADD) so a late node gets all of it.
Obstacle[] obstacles
