// Typeset the math pymdownx.arithmatex leaves in elements of class "arithmatex" (generic mode:
// \( … \) inline, \[ … \] display) with the KaTeX copy vendored under assets/katex/, so the
// site needs no network. Material's document$ fires on every page, instant navigation included.
function typesetMath() {
  for (const element of document.querySelectorAll(".arithmatex")) {
    renderMathInElement(element, {
      delimiters: [
        { left: "\\(", right: "\\)", display: false },
        { left: "\\[", right: "\\]", display: true },
      ],
      throwOnError: false,
    });
  }
}

if (typeof document$ !== "undefined") {
  document$.subscribe(typesetMath);
} else {
  document.addEventListener("DOMContentLoaded", typesetMath);
}
