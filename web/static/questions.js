// The questions a real cell's trial run waits on (lay a scene out, confirm a place, a failed item still in the
// tote?), polled every two seconds and answered with Yes / No. An answer someone else gave first is shown, not
// overwritten (the server answers 409). DOM calls only: the CSP allows no inline script or style.
const POLL_MS = 2000;
const panel = document.getElementById("questions");
const list = document.getElementById("question-list");
const error = document.getElementById("question-error");

function html(tag, props = {}, parent = null) {
  const el = Object.assign(document.createElement(tag), props);
  if (parent) parent.append(el);
  return el;
}

function showError(message) {
  error.textContent = message;
  error.hidden = !message;
}

async function answer(question, yes) {
  for (const button of list.querySelectorAll(`button[data-question="${question.id}"]`)) button.disabled = true;
  const response = await fetch(`/api/v1/trials/questions/${question.id}/answer`, {
    method: "POST",
    headers: { "content-type": "application/json" },
    body: JSON.stringify({ answer: yes }),
  });
  if (response.status === 403) {
    showError("only a reviewer or an admin answers the cell's questions: they let the arms move");
  } else if (response.status === 409) {
    const body = await response.json();
    showError(body.detail || `question ${question.id} was answered already`);
  } else if (!response.ok) {
    showError(`question ${question.id}: the answer was not taken (HTTP ${response.status})`);
  } else {
    showError("");
  }
  await refresh();
}

function render(questions) {
  list.replaceChildren();
  for (const q of questions) {
    const li = html("li", { className: "question" }, list);
    li.dataset.testid = "question";
    li.dataset.kind = q.kind;
    html("span", { className: "question-text", textContent: q.text }, li);
    for (const [label, yes] of [["Yes", true], ["No", false]]) {
      const button = html("button", { type: "button", textContent: label, className: yes ? "primary" : "" }, li);
      button.dataset.question = String(q.id);
      button.dataset.testid = yes ? "answer-yes" : "answer-no";
      button.addEventListener("click", () => answer(q, yes));
    }
  }
  panel.hidden = questions.length === 0 && error.hidden;
  panel.dataset.count = String(questions.length);
}

async function refresh() {
  try {
    const response = await fetch("/api/v1/trials/questions");
    if (response.ok) render(await response.json());
  } catch (exc) {
    showError(`the cell's questions could not be read: ${exc}`);
  }
}

refresh();
setInterval(refresh, POLL_MS);
