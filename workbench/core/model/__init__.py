"""The head model: parts, landmarks, muscles, and how a head deforms with a warp."""
