mod compare;
mod pathtrace;
