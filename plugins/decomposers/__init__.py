"""Built-in task decomposers: instruction -> ordered stages whose targets the SAF follows."""
